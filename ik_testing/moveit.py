"""
The MoveIt tests' precondition: moveit_msgs and pymoveit2 importable, else skip (or fail).

moveit_msgs comes from the ROS installation (ros-jazzy-moveit-msgs) or, here, from
../shared/ros-interfaces/install.sh .venv; pymoveit2 from requirements.txt. Where CI built
them (.ci/run sets IK_SERVICE_REQUIRE_MOVEIT=1) their absence is a failure, never a skip.
"""

import os

import pytest

#: The environment variable under which the MoveIt tests must run.
REQUIRE = 'IK_SERVICE_REQUIRE_MOVEIT'


def require_moveit():
    """Skip the calling test module (at import) unless moveit_msgs and pymoveit2 import."""
    try:
        from moveit_msgs.srv import GetPositionIK
        import pymoveit2  # noqa: F401 - the import is the check

        GetPositionIK.Request()
    except Exception as exc:  # noqa: B902 - any failure to import is the reason
        reason = (f'moveit_msgs or pymoveit2 cannot be imported ({type(exc).__name__}: '
                  f'{exc}); run ../shared/ros-interfaces/install.sh .venv, or install '
                  'ros-jazzy-moveit-msgs')
        if os.environ.get(REQUIRE) == '1':
            pytest.fail(f'{REQUIRE}=1 but {reason}', pytrace=False)
        pytest.skip(reason, allow_module_level=True)
