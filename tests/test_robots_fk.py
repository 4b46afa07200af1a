"""Joint conventions: the models' flange FK equals the manufacturers' published DH at random
configurations (so trajectories computed here stream to the robots unchanged), and matches the
reference FK values tabulated from the URDFs (reference/kinematics.md §6)."""
import numpy as np
import pytest

import robots
from robots.dh import dh_fk


@pytest.mark.parametrize("name", ["franka_panda", "kinova_gen3_7dof", "kinova_gen3_6dof", "kinova_jaco2_6dof", "ur5"])
def test_flange_fk_matches_published_dh_within_1mm(name):
    r = robots.load(name)
    dh = r.config.dh
    assert dh is not None, f"{name} config has no [dh] table"
    rng = np.random.default_rng(1)
    lo = np.maximum(r.config.arm_limits.position_min, -np.pi)
    hi = np.minimum(r.config.arm_limits.position_max, np.pi)
    worst_p = worst_r = 0.0
    for _ in range(100):
        qa = rng.uniform(lo, hi)
        T = r.fk(np.concatenate([qa, [0.0, 0.0]]), "flange")
        D = dh_fk(dh, qa)
        worst_p = max(worst_p, float(np.linalg.norm(T.p - D.p)))
        worst_r = max(worst_r, float(np.arccos(np.clip((np.trace(T.R.T @ D.R) - 1) / 2, -1, 1))))
    assert worst_p < 1e-3, f"{name}: flange position differs from DH by {worst_p * 1e3:.3f} mm"
    assert worst_r < np.radians(0.05), f"{name}: flange orientation differs from DH by {np.degrees(worst_r):.4f} deg"


# Reference FK of the tool frame (URDF chain, numpy) from reference/kinematics.md §6.
REFERENCE = {
    "kinova_gen3_7dof": [
        ((0, 0, 0, 0, 0, 0, 0), (0, -0.02486, 1.187385)),
        ((0, 0, -3.14, -2.51, 0, 0.96, 1.57), (0.353047, 0.000783, 0.455336)),
        ((-1.713198, -0.820923, 1.868402, 0.905949, -0.684179, -0.698838, 0.617692), (0.363876, -0.622509, 0.681856)),
    ],
    "kinova_gen3_6dof": [
        ((0, 0, 0, 0, 0, 0), (0, 0.00135, 1.176625)),
        ((-1.713198, -0.820923, 1.528458, 1.107441, -0.455162, -1.050461), (0.156891, -0.63842, 0.261502)),
    ],
    "franka_panda": [
        ((0, 0, 0, 0, 0, 0, 0), (0.088, 0, 0.926)),
        ((0, -0.785398, 0, -2.356194, 0, 1.570796, 0.785398), (0.306891, 0, 0.590282)),
        ((-1.579979, -0.646037, 1.723114, -1.041683, -0.630977, 1.237209, 0.56966), (0.475845, 0.301624, 0.747002)),
    ],
}


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_flange_fk_matches_urdf_reference_table(name):
    r = robots.load(name)
    for q, xyz in REFERENCE[name]:
        T = r.fk(np.concatenate([q, [0.0, 0.0]]), "flange")
        # 7-DoF rows use the exact pi of our MJCF vs the URDF's 3.1416: sub-0.1 mm.
        assert np.linalg.norm(T.p - np.array(xyz)) < 2e-4, (name, q, T.p, xyz)


def test_utensil_fk_matches_flair_xacro():
    """Tip relative to the Kinova flange at (pitch, roll) = (0, 0) and (0.5, 0): kinematics.md §5."""
    r = robots.load("kinova_gen3_7dof")
    q = np.zeros(len(r.joints))
    for pitch, expect in ((0.0, (0, 0, 0.332583)), (0.5, (0, 0.067159, 0.315434)), (-0.5, (0, -0.067159, 0.315434))):
        q[-2] = pitch
        F, T = r.fk(q, "flange"), r.fk(q, "fork_tip")
        rel = F.R.T @ (T.p - F.p)
        assert np.allclose(rel, expect, atol=2e-6), (pitch, rel)
