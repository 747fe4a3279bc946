"""Does the physics judge simulate the same object with and without the grasp file's object/
group? (Before 8c3ea25, `acbins evaluate --judge physics` built its judge from the mesh alone,
while `synth --judge physics` and the physics hard negatives passed the file's properties.)

    python docs/experiments/fair-comparison/study/check_object_info.py STORE

Prints, over every object of STORE, the largest relative difference in mass, centre of mass
(relative to 1 cm) and inertia between the two, and the objects whose friction or density in
the file differs from the judge's defaults. 0 and none: the two judges are the same.
"""

import sys

import numpy as np

from acbins.sim.judge import _mesh_mass_inputs
from acbins.sim.model import SceneParams, mass_properties
from acbins.store.reader import open_store

store = open_store(sys.argv[1])
defaults = SceneParams()
worst, other = 0.0, []
for i in range(store.n_objects):
    info = store.object_info(i) or {}
    volume, com, inertia = _mesh_mass_inputs(store.mesh(i))
    a = mass_properties(volume, com, inertia, defaults.density, None)
    b = mass_properties(volume, com, inertia, defaults.density, info)
    worst = max(worst, abs(a.mass - b.mass) / b.mass, float(np.abs(a.com - b.com).max()) / 0.01,
                float(np.abs(a.inertia - b.inertia).max() / np.abs(b.inertia).max()))
    if info.get("friction", defaults.friction) != defaults.friction or (
        info.get("density", defaults.density) != defaults.density
    ):
        other.append(str(store.objects.id[i]))
print(f"{store.n_objects} objects: largest relative difference {worst:.3g}; "
      f"friction or density other than the defaults: {', '.join(other) or 'none'}")
