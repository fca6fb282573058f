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
The graph of a scenario, and the processes that run it.

build turns a scenario into node specs and parameter files (plain data); launch is the
launcher and its supervisor; group runs several nodes in one process; sitl and view are
the launch hooks of ``--backend mavlink`` and ``--view``.
"""
