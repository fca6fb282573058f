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
The basis parameters of the nodes that evaluate ``K`` (SPEC §1, (2.28)).

``core.field.BASIS_SCHEMA`` as declared ROS parameters: the environment, adaptation,
path controller, persistent and collision arbiter nodes add :data:`BASIS_PARAMS` to
their own and build the basis with :func:`make_basis`. The declaration is the one check
of node parameters given by hand (a params file, ``--ros-args -p``): the schema's range
and check, refused with the parameter's name (``ros.parameters``); a scenario's basis was
checked at load (``core.scenario``) and arrives through ``graph.build.build_graph``.
"""

from ..core.field import basis_from_params, BASIS_SCHEMA
from ..ros.parameters import Param

BASIS_PARAMS = tuple(Param(p.name, p.default, p.description, lo=p.lo, hi=p.hi, check=p.check)
                     for p in BASIS_SCHEMA)


def make_basis(cfg):
    """Return ``(Region, TruncatedGaussianBasis)`` from a node's (checked) basis parameters."""
    return basis_from_params(cfg.region, cfg.basis_grid, cfg.basis_sigma, cfg.basis_rho_trunc)
