# Copyright 2025 ik_service developers
#
# Licensed under the Apache License, Version 2.0 (the "License");
# you may not use this file except in compliance with the License.
# You may obtain a copy of the License at
#
#     http://www.apache.org/licenses/LICENSE-2.0
#
# Unless required by applicable law or agreed to in writing, software
# distributed under the License is distributed on an "AS IS" BASIS,
# WITHOUT WARRANTIES OR CONDITIONS OF ANY KIND, either express or implied.
# See the License for the specific language governing permissions and
# limitations under the License.

"""The ament pep257 (docstring) check over every Python file of the repository."""

import os
from pathlib import Path

from ament_pep257.main import main
import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
# colcon's and the virtualenv's directories hold code that is not ours.
EXCLUDED_DIRS = ('.venv', 'build', 'install', 'log')


@pytest.mark.linter
@pytest.mark.pep257
def test_pep257():
    excludes = [os.path.join(str(REPO_ROOT), d) for d in EXCLUDED_DIRS]
    rc = main(argv=[str(REPO_ROOT), '--exclude', *excludes])
    assert rc == 0, 'Found code style errors / warnings'
