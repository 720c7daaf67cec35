"""The sensor model's kernel as it was before the pair pruning and the per-segment tables
(fuzzyseg_cli/grid/observe.py ``_sensor_model``, a plain scan of every pair of each block
in the window): the reference the compiled kernel must equal bit for bit."""

import math

import numpy as np
from numba import njit

from fuzzyseg_cli.grid.belief import insert2, trap_union, wrap


@njit(cache=False)
def sensor_model_scan(band, geom, obs, window, mass, scratch, two):  # noqa: ANN001, ANN202
    """The union over map segments in ``window``, as compact arrays of the touched cells:
    ``(cells, height, heading, core, support, low, height2, heading2, core2, support2)``;
    the scratch arrays are left zero again.

    Tuples, unpacked here: ``band`` (the :class:`BandIndex` arrays, :meth:`BandIndex.arrays`),
    ``geom`` (x0, y0 [m], cell size [m], cols), ``obs`` (the observed line ρ [m], θ [rad],
    tρ (4,), heading core and support [rad], end points (2, 2), extent margin [m]),
    ``window`` (r0, r1, c0, c1), ``mass`` (sub-cell offsets x, y (cells,), spread),
    ``scratch`` ((9, cells) float32: heights, centres, cores, supports, lows and the second
    hypothesis' heights, centres, cores, supports; touched cells); ``two``: keep a second
    hypothesis. Only the blocks the window overlaps are read; a cell lies in one block, where its
    segments come in ascending order, as in a scan of every segment.
    """
    (blocks, block_beg, pair_seg, pair_beg, cell, dist, side, phi, start, unit, length,
     rho_extra, theta_extra) = band
    x0, y0, cs, cols = geom
    rho_o, theta_o, tr, k_th, s_th, ends_b, margin = obs
    r0, r1, c0, c1 = window
    off_x, off_y, spread = mass
    sc, touched = scratch
    s_h, s_c, s_k, s_s, s_low = sc[0], sc[1], sc[2], sc[3], sc[4]
    s_h2, s_c2, s_k2, s_s2 = sc[5], sc[6], sc[7], sc[8]
    n = 0
    half = 0.5 * cs
    bs, b_rows, b_cols = blocks[0], blocks[1], blocks[2]
    br1 = min((r1 - 1) // bs + 1, b_rows) if r1 > r0 else 0
    bc1 = min((c1 - 1) // bs + 1, b_cols) if c1 > c0 else 0
    for br in range(max(r0, 0) // bs, br1):
        for bc in range(max(c0, 0) // bs, bc1):
            b = br * b_cols + bc
            for p in range(block_beg[b], block_beg[b + 1]):
                j = pair_seg[p]
                lo_i, hi_i = pair_beg[p], pair_beg[p + 1]
                reach = half * (abs(math.cos(phi[j])) + abs(math.sin(phi[j])))  # centre to corner
                grow = spread * reach  # the robot may be anywhere near its cell's mass
                ta = tr[0] + rho_extra[j, 0] - grow
                td = tr[3] + rho_extra[j, 3] + grow
                tb = tr[1] + rho_extra[j, 1] - grow
                tc = tr[2] + rho_extra[j, 2] + grow
                dband = dist[lo_i:hi_i]  # distances of cell centres: a cell's reach wider
                i0 = lo_i + np.searchsorted(dband, rho_o + ta - reach)
                i1 = lo_i + np.searchsorted(dband, rho_o + td + reach, side="right")
                kj = k_th + theta_extra[j, 0]
                sj = s_th + theta_extra[j, 1]
                cphi, sphi = math.cos(phi[j]), math.sin(phi[j])
                # the induced heading of either side of the line, and its cos and sin
                th_p = wrap(phi[j] + math.pi - theta_o)
                th_m = wrap(phi[j] - theta_o)
                ct_p, st_p = math.cos(th_p), math.sin(th_p)
                ct_m, st_m = math.cos(th_m), math.sin(th_m)
                for i in range(i0, i1):
                    q = cell[i]
                    qr = q // cols
                    qc = q - qr * cols
                    if qr < r0 or qr >= r1 or qc < c0 or qc >= c1:
                        continue
                    # distance from the cell's mass (its sub-cell position), not its centre
                    mx, my = off_x[q] * cs, off_y[q] * cs
                    d_mass = abs(side[i] * dist[i] + mx * cphi + my * sphi)
                    e = d_mass - rho_o
                    if e < tb:
                        mu = (e - ta) / max(tb - ta, 1e-12)
                    elif e > tc:
                        mu = (td - e) / max(td - tc, 1e-12)
                    else:
                        mu = 1.0
                    if mu <= 0.0:
                        continue
                    if side[i] > 0:
                        th, ct, st = th_p, ct_p, st_p
                    else:
                        th, ct, st = th_m, ct_m, st_m
                    x = x0 + (qc + 0.5) * cs + mx
                    y = y0 + (qr + 0.5) * cs + my
                    ok = True
                    for m in range(2):
                        px = x + ct * ends_b[m, 0] - st * ends_b[m, 1] - start[j, 0]
                        py = y + st * ends_b[m, 0] + ct * ends_b[m, 1] - start[j, 1]
                        t = px * unit[j, 0] + py * unit[j, 1]
                        if t < -margin or t > length[j] + margin:
                            ok = False
                            break
                    if not ok:
                        continue
                    if s_h[q] <= 0.0:
                        touched[n] = q
                        n += 1
                        s_h[q], s_c[q], s_k[q], s_s[q] = mu, th, kj, sj
                    elif two:
                        a = insert2(s_h[q], s_c[q], s_k[q], s_s[q], s_h2[q], s_c2[q], s_k2[q],
                                    s_s2[q], mu, th, kj, sj, 0.0)
                        s_h[q], s_c[q], s_k[q], s_s[q] = a[0], a[1], a[2], a[3]
                        s_h2[q], s_c2[q], s_k2[q], s_s2[q] = a[4], a[5], a[6], a[7]
                        if a[8] > s_low[q]:
                            s_low[q] = a[8]
                    else:
                        h, c, k, s, dropped = trap_union(s_h[q], s_c[q], s_k[q], s_s[q], mu,
                                                         th, kj, sj)
                        s_h[q], s_c[q], s_k[q], s_s[q] = h, c, k, s
                        if dropped > s_low[q]:
                            s_low[q] = dropped
    cells = touched[:n].copy()
    o = [np.empty(n, np.float32) for _ in range(9)]
    for i in range(n):
        q = cells[i]
        o[0][i], o[1][i], o[2][i], o[3][i], o[4][i] = s_h[q], s_c[q], s_k[q], s_s[q], s_low[q]
        o[5][i], o[6][i], o[7][i], o[8][i] = s_h2[q], s_c2[q], s_k2[q], s_s2[q]
        s_h[q] = 0.0
        s_h2[q] = 0.0
        s_low[q] = 0.0
    return cells, o[0], o[1], o[2], o[3], o[4], o[5], o[6], o[7], o[8]


