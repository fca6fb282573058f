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
The ROS 2 layer under the nodes: what every node process shares, on rclpy.

``parameters`` (a node's declared parameters), ``polled`` (subscriptions read without a
callback per message), ``lockstep`` (the inputs held by step), ``node`` (the nodes' base
class: parameters, bad input, checkpoints, diagnostics), ``signals`` and ``spin`` (the
executor, the one spin loop, a node process's life); ``conversions`` (messages with their
validation contract), ``qos`` (the topic contract's profiles), ``dds_shm`` (Fast DDS
shared-memory housekeeping) and ``netcheck`` (what the launcher refuses on a public
network). Importing this package does not import rclpy; its modules do.
"""
