"""The sliding cable (Sautter et al. 2021, eq. 4-8): a rope over an ordered path of nodes with
stick/slip friction at the interior nodes.

Modules, one concept each:

- `chain`: chain kinematics (segment geometry, chain lengths, tensions, energy, nodal force);
- `friction`: the node's friction law in log-tension form;
- `return_mapping`: the return mapping of all friction nodes at once (active-set Newton) and
  its `ReturnMapStatus`; its fallbacks `active_set` (exact group tensions) and `dual_dp`
  (exact dual dynamic programming);
- `element`: `SlidingCable`, the element on plain (n, 3) arrays of the path nodes;
- `tangent`: its consistent static tangent (`dense_tangent`, `CableTangentMatrix`);
- `component`: `SlidingCableComponent`, the element on the structure's global nodal state.

The kernels are Numba functions on plain arrays; the package imports only numpy and numba
(petsc4py and the nodal state are imported where a component is attached), so the element
can be tested without dolfinx.
"""
from .component import SlidingCableComponent
from .element import SlidingCable
from .return_mapping import ReturnMapStatus
from .tangent import CableTangentMatrix, dense_tangent, finite_difference_tangent

__all__ = ["SlidingCable", "SlidingCableComponent", "ReturnMapStatus", "CableTangentMatrix",
           "dense_tangent", "finite_difference_tangent"]
