"""The thin rclpy adapter: converts messages, calls the core, maps results to responses."""
