import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from stewart_env import StewartModel  # noqa: E402


@pytest.fixture(scope="session")
def table1() -> StewartModel:
    return StewartModel.table1()


def random_geometry(rng: np.random.Generator) -> StewartModel:
    """A non-circular, non-planar machine: perturbed joint circles with out-of-plane offsets."""
    a = np.radians([-50, 50, 70, 170, -170, -70]) + rng.uniform(-0.1, 0.1, 6)
    b = np.radians([-2, 2, 118, 122, -122, -118]) + rng.uniform(-0.1, 0.1, 6)
    rl = 1.0 + rng.uniform(-0.15, 0.15, 6)
    ru = 0.8 + rng.uniform(-0.15, 0.15, 6)
    B = np.stack([rl * np.cos(a), rl * np.sin(a), rng.uniform(-0.08, 0.08, 6)], 1)
    P = np.stack([ru * np.cos(b), ru * np.sin(b), rng.uniform(-0.08, 0.08, 6)], 1)
    a_, b_ = rng.uniform(20, 80, 2)
    Ip = np.diag([a_, b_, rng.uniform(abs(a_ - b_), a_ + b_)])  # a realisable body
    Rr = np.linalg.qr(rng.normal(size=(3, 3)))[0]
    def rod(ax_lo, ax_hi, tr_lo, tr_hi):  # slender body: |I_y - I_z| <= I_axial (realisable)
        ax = rng.uniform(ax_lo, ax_hi, 6)
        ty = rng.uniform(tr_lo, tr_hi, 6)
        return np.column_stack([ax, ty, ty + rng.uniform(-1, 1, 6) * ax])

    return StewartModel(
        B,
        P,
        lower_mass=rng.uniform(20, 50, 6),
        upper_mass=rng.uniform(20, 50, 6),
        lower_com=rng.uniform(0.3, 0.6, 6),
        upper_com=rng.uniform(0.3, 0.6, 6),
        lower_inertia=rod(0.02, 0.1, 1, 3),
        upper_inertia=rod(0.005, 0.05, 1, 2),
        platform_mass=rng.uniform(100, 300),
        platform_inertia=Rr @ Ip @ Rr.T,
        payload=rng.uniform(0, 100),
        name="random",
    )


def random_poses(model: StewartModel, rng: np.random.Generator, n: int, trans=0.12, rot=0.15) -> np.ndarray:
    """``n`` poses around home whose legs are all inside the stroke."""
    out = []
    while len(out) < n:
        q = model.home + np.concatenate([rng.uniform(-trans, trans, (4 * n, 3)), rng.uniform(-rot, rot, (4 * n, 3))], 1)
        out.extend(q[model.in_stroke(q)])
    return np.array(out[:n])


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)
