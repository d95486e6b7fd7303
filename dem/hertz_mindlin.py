"""The names of the Hertz-Mindlin law and the contact material, importable from here as
before: the law lives in dem.contact_laws.hertz_mindlin, the material in dem.contact_material."""
from .contact_laws.hertz_mindlin import (_THORNTON_H, _GAMMA_CACHE, _acc,  # noqa: F401
                                         damping_ratio, gamma_thornton, hertz_contact_duration,
                                         hertz_max_overlap, hertz_peak_force, hm_force,
                                         hm_tangential, restitution_of_gamma)
from .contact_material import (ContactMaterial, effective_shear, effective_young,  # noqa: F401
                               pair_friction_restitution)
