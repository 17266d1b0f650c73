"""The concealed-effect benchmark's draw: a hidden parametric effect is the model's error.

The nominal model is detuned by up to 3 % in R, L, J, B and Ke = Kt (psi_pm), except in the
parameter a hidden effect changes (J for inertia_error, B for viscous_friction, the EMF
constant for back_emf_error): there the nominal model keeps the machine file's value, so the
drawn size is exactly what the model lacks.
"""

import numpy as np
import pytest

from drive_core.machines import load_machine
from drive_diagnosis.bench import MACHINE_FILES, draw_case

OWN = {"inertia_error": ("J",), "viscous_friction": ("B",), "back_emf_error": ("Ke", "Kt", "psi_pm")}


@pytest.mark.parametrize("sizes", ["normal", "hard"])
def test_hidden_parameter_keeps_the_machine_files_value(sizes):
    rng = np.random.default_rng(11)
    seen = set()
    detuned = 0
    for i in range(150):
        c = draw_case(rng, i, ("dc", "pmsm", "induction"), sizes)
        P = load_machine(MACHINE_FILES[c["kind"]]).parameters
        nom = c["nominal_overrides"]["parameters"]
        own = {k for e in c["hidden"] for k in OWN.get(e, ())}
        for k, v in nom.items():
            ref = getattr(P, k)
            if k in own:
                assert v == ref, (c["hidden"], k)
                seen.add(k)
            else:
                assert abs(v / ref - 1.0) <= 0.0300001, k
                detuned += v != ref
    assert {"J", "B"} <= seen and seen & {"Ke", "psi_pm"}
    assert detuned > 100
