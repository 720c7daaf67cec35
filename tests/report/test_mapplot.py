"""The fuzzy segment map plot (paper's Fig. 4 style)."""

from __future__ import annotations

import numpy as np

from fuzzyseg_cli.linemap import LineMap
from fuzzyseg_cli.report.mapplot import band_polygons, plot_segment_map


def fuzzy_map() -> LineMap:
    starts = np.array([[0.0, 0.0], [4.0, 0.0]])
    ends = np.array([[4.0, 0.0], [4.0, 3.0]])
    t = np.array([[-0.04, -0.02, 0.02, 0.04], [-0.3, -0.1, 0.1, 0.3]])
    return LineMap(starts, ends, np.array(["wall", "glass"]), rho=np.array([0.0, 4.0]),
                   theta=np.array([np.pi / 2, 0.0]), t_rho=t, t_theta=t * 0.01,
                   k=np.array([100, 12]))


def test_band_polygons_span_the_rho_support_around_the_segment():
    poly = band_polygons(np.array([[0.0, 0.0]]), np.array([[4.0, 0.0]]), np.array([-0.1]),
                         np.array([0.2]))
    assert poly.shape == (1, 4, 2)
    assert np.allclose(poly[0, :, 1], [-0.1, -0.1, 0.2, 0.2])
    assert np.allclose(poly[0, :, 0], [0.0, 4.0, 4.0, 0.0])


def test_plot_writes_a_png_atomically(tmp_path):
    ref = LineMap(np.array([[0.0, 0.0]]), np.array([[4.0, 0.0]]), np.array(["wall"]))
    out = tmp_path / "sub" / "map.png"
    plot_segment_map(fuzzy_map(), out, reference=ref, title="two segments")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert [p.name for p in out.parent.iterdir()] == ["map.png"]  # no temporary left
    plain = tmp_path / "plain.png"
    plot_segment_map(ref, plain)  # a plain (non-fuzzy) map draws too
    assert plain.stat().st_size > 1000
