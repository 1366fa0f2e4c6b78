import numpy as np

from stewart_env.workspace import plot_workspace, workspace


def test_workspace_contains_home_and_circle_mission(table1, tmp_path):
    ws = workspace(table1, z=np.arange(0.9, 1.31, 0.1))
    assert ws.contains(table1.home[:3])
    # eq. 17's circle (radius 0.01 m at z = 1) lies inside, as the paper states
    t = np.linspace(0, 2 * np.pi, 50)
    for x, y in zip(0.01 * np.sin(t), 0.01 * (1 - np.cos(t))):
        assert ws.contains([x, y, 1.0])
    assert not ws.contains([1.2, 1.2, 1.0])
    # every reachable grid point really has its legs in the stroke
    k, j, i = np.nonzero(ws.reachable)
    q = np.column_stack([ws.x[i], ws.y[j], ws.z[k], np.zeros((k.size, 3))])
    assert table1.in_stroke(q).all()
    assert 0 < ws.volume < 4.0
    plot_workspace(ws, str(tmp_path / "ws.png"))
    assert (tmp_path / "ws.png").stat().st_size > 5000
