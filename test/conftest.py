# Copyright 2026 The infopath_ros authors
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

"""
Test-wide settings.

DDS must stay on loopback and every test run gets its own ROS domain, so that test runs
on the same machine never see each other and nothing is multicast off the machine.
This runs before any test module imports rclpy.
"""

import os

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
if 'INFOPATH_TEST_DOMAIN_ID' in os.environ:
    os.environ['ROS_DOMAIN_ID'] = os.environ['INFOPATH_TEST_DOMAIN_ID']
else:
    # Domains 1..100 are valid with the default port mapping; derive one from the pid.
    os.environ['ROS_DOMAIN_ID'] = str(1 + os.getpid() % 100)
os.environ.setdefault('MPLBACKEND', 'Agg')

# Fast DDS shared-memory ports left by killed processes of earlier runs hang new
# participants (infopath_ros/ros/dds_shm.py): start from segments that are in use only.
from infopath_ros.ros.dds_shm import clean_stale_segments  # noqa: E402

clean_stale_segments()
