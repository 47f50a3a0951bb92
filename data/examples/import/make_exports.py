#!/usr/bin/env python3
"""Generates the two example telemetry exports of docs/import.md from simulated datasets.

The exports were generated once with

    hamilton simulate data/examples/import/scenario_ground_station.json --seed 3 --out /tmp/gs
    hamilton simulate data/examples/import/scenario_obc_gps.json --seed 3 --out /tmp/obc
    python3 data/examples/import/make_exports.py /tmp/gs /tmp/obc data/examples/import

and are kept in the repository (this script is kept beside them to show how they were made; it
needs nothing beyond the Python standard library). The tracker attitudes are the simulator's true
body attitude times the tracker mounting, q_I_S = q_I_B * q_B_S, rotated by Gaussian noise of
(6, 6, 40) arcsec about the sensor's x, y, z (z the boresight), then written in each export's own
conventions, with the defects a real export has:

  ground_station_pass.csv  ISO-8601 UTC times, gyro in deg/s, tracker st1 as q_S_I scalar-first
                           (w, x, y, z); one packet received twice; 8 s of packets lost.
  obc_gyro.csv,            GPS week and seconds of week, gyro in rad/s, trackers st1 and st2 as
  obc_startracker.csv      q_I_S scalar-last with per-row sigma in arcsec; some packets out of
                           order. The record spans the leap second 2016-12-31T23:59:60Z and the
                           GPS week change 1929 -> 1930.
"""
import json
import math
import os
import random
import sys

ARCSEC = math.pi / 180.0 / 3600.0
NOISE_ARCSEC = (6.0, 6.0, 40.0)


def qmul(a, b):  # Hamilton product, [x, y, z, w]
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return [aw * bx + bw * ax + ay * bz - az * by,
            aw * by + bw * ay + az * bx - ax * bz,
            aw * bz + bw * az + ax * by - ay * bx,
            aw * bw - ax * bx - ay * by - az * bz]


def qexp(v):
    a = math.sqrt(sum(c * c for c in v))
    if a == 0.0:
        return [0.0, 0.0, 0.0, 1.0]
    s = math.sin(a / 2) / a
    return [v[0] * s, v[1] * s, v[2] * s, math.cos(a / 2)]


def canonical(q):
    return [-c for c in q] if q[3] < 0 else q


def read_csv(path):
    with open(path) as f:
        lines = f.read().splitlines()
    head = lines[0].split(',')
    return [dict(zip(head, map(float, line.split(',')))) for line in lines[1:]]


def tracker_attitude(truth_row, q_B_S, rng):
    q_I_B = [truth_row['qx'], truth_row['qy'], truth_row['qz'], truth_row['qw']]
    noise = [rng.gauss(0.0, s * ARCSEC) for s in NOISE_ARCSEC]
    return canonical(qmul(qmul(q_I_B, q_B_S), qexp(noise)))


def iso(t):
    # 2026-03-20 has no leap second: plain calendar arithmetic from 00:00:00Z.
    ms = round(t * 1000)
    s, ms = divmod(ms, 1000)
    m, s = divmod(s, 60)
    h, m = divmod(m, 60)
    return f"2026-03-20T{h:02d}:{m:02d}:{s:02d}.{ms:03d}Z"


def ground_station(sim, out):
    info = json.load(open(os.path.join(sim, 'dataset.json')))
    q_B_S = info['star_trackers'][0]['q_body_sensor']
    gyro = read_csv(os.path.join(sim, 'gyro.csv'))
    truth = read_csv(os.path.join(sim, 'truth.csv'))
    rng = random.Random(1)
    rows = []
    for i, (g, tr) in enumerate(zip(gyro, truth)):
        assert g['t'] == tr['t']
        x, y, z, w = tracker_attitude(tr, q_B_S, rng)
        q_S_I = [-x, -y, -z, w]  # the conjugate; written w first
        d = 180.0 / math.pi
        rows.append(f"{1000 + i},{iso(g['t'])},KIR,{g['wx'] * d:.10e},{g['wy'] * d:.10e},{g['wz'] * d:.10e},"
                    f"{q_S_I[3]:.9f},{q_S_I[0]:.9f},{q_S_I[1]:.9f},{q_S_I[2]:.9f}")
    kept = []
    for i, r in enumerate(rows):
        t = gyro[i]['t']
        if 40.0 < t <= 48.0:
            continue  # lost in a drop-out of the downlink
        kept.append(r)
        if abs(t - 20.0) < 1e-9:
            kept.append(r)  # the same packet received twice
    with open(os.path.join(out, 'ground_station_pass.csv'), 'w') as f:
        f.write('frame,utc,station,gyro_x_dps,gyro_y_dps,gyro_z_dps,st1_q0,st1_q1,st1_q2,st1_q3\n')
        f.write(''.join(r + '\n' for r in kept))


def gps(t):
    # UTC 2016-12-31T23:59:40Z is GPS week 1929, 604797 s (GPS - UTC = 17 s until the leap second);
    # dataset t counts SI seconds, so GPS time is that plus t, leap second or not.
    total = round((1929 * 604800 + 604797) * 1000) + round(t * 1000)
    week, ms = divmod(total, 604800 * 1000)
    return f"{week},{ms // 1000}.{ms % 1000:03d}"


def obc(sim, out):
    info = json.load(open(os.path.join(sim, 'dataset.json')))
    mounts = [tr['q_body_sensor'] for tr in info['star_trackers']]
    gyro = read_csv(os.path.join(sim, 'gyro.csv'))
    truth = read_csv(os.path.join(sim, 'truth.csv'))
    rows = [f"{gps(g['t'])},{g['wx']:.12e},{g['wy']:.12e},{g['wz']:.12e}" for g in gyro]
    # Packets stored out of order by the on-board recorder: two swapped, one three rows late.
    rows[123], rows[124] = rows[124], rows[123]
    rows.insert(303, rows.pop(300))
    with open(os.path.join(out, 'obc_gyro.csv'), 'w') as f:
        f.write('gps_week,gps_seconds,wx,wy,wz\n')
        f.write(''.join(r + '\n' for r in rows))
    rng = random.Random(2)
    st = []
    for tr in truth[::5]:  # 2 Hz
        fields = [gps(tr['t'])]
        for q_B_S in mounts:
            q = tracker_attitude(tr, q_B_S, rng)
            fields += [f"{c:.9f}" for c in q] + [f"{s:g}" for s in NOISE_ARCSEC]
        st.append(','.join(fields))
    st[40], st[41] = st[41], st[40]
    head = ['gps_week', 'gps_seconds']
    for n in ('st1', 'st2'):
        head += [f"{n}_qx", f"{n}_qy", f"{n}_qz", f"{n}_qw", f"{n}_sig_x", f"{n}_sig_y", f"{n}_sig_z"]
    with open(os.path.join(out, 'obc_startracker.csv'), 'w') as f:
        f.write(','.join(head) + '\n')
        f.write(''.join(r + '\n' for r in st))


if __name__ == '__main__':
    if len(sys.argv) != 4:
        sys.exit(__doc__)
    ground_station(sys.argv[1], sys.argv[3])
    obc(sys.argv[2], sys.argv[3])
