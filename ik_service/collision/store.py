"""
The node's one obstacle scene: replaced as a whole, under a lock, never half-changed.

`SceneStore` holds the current `Scene` (immutable): a change builds a new scene from the
current one and replaces it, and a failed change leaves it as it was. Every solve takes
the scene once, at its start. ROS-free, like the rest of `ik_service.collision`.
"""

import threading

from ik_service.collision.scene import Scene


class SceneStore:
    """The current obstacle Scene (None before the first robot) and the lock of its changes."""

    def __init__(self, published=lambda scene: None):
        """published(scene): called with every new scene, under the lock (in order)."""
        self._scene = None
        self._lock = threading.Lock()
        self._published = published

    @property
    def scene(self):
        """Return the current Scene, or None before the first robot."""
        return self._scene

    @property
    def ids(self):
        """Return the ids of the current scene's obstacles, in order ([] before a robot)."""
        scene = self._scene
        return [] if scene is None else list(scene.ids)

    def for_robot(self, frame_names):
        """
        Keep the obstacles on the frames of a new robot; return the ids of those removed.

        frame_names: the new robot's frames; before the first robot the scene starts empty.
        """
        with self._lock:
            dropped = ()
            if self._scene is None:
                self._scene = Scene(frame_names)
            else:
                self._scene, dropped = self._scene.for_frames(frame_names)
            self._published(self._scene)
        return dropped

    def change(self, change, prepare=lambda scene: None):
        """
        Replace the scene by what `change` makes of it (a Scene); return the new scene.

        prepare(scene): called with the new scene before it replaces the old (the collision
        geometry is built there, so a solve meanwhile keeps the old scene and never waits on
        the build). Whatever change or prepare raises leaves the scene as it was (and is
        raised).
        """
        with self._lock:
            scene = change(self._scene)
            prepare(scene)
            self._scene = scene
            self._published(self._scene)
            return self._scene
