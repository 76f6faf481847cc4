"""Model speed: batched and single evaluations against a plain per-element Python loop.

Run: source scripts/env.sh && python bench/model_bench.py [--batch 1000000]
Prints medians and p99 over repeats; ratios are against the loop measured in the same run.
"""

import argparse
import math
import time

import numpy as np

from flipper_control.model.body import SwimmingBody
from flipper_control.model.estimate import estimate_pair, table_estimate_pair
from flipper_control.model.evaluate import evaluate, ModelTable
from flipper_control.model.geometry import load_geometry
from flipper_control.model.membrane import membrane_state


def loop_reference(geometry, thetas, omega: float):
    """Evaluate the same equations one element at a time in a Python loop."""
    out = []
    for theta in thetas:
        point = evaluate(geometry, float(theta), omega, 0.0)
        out.append((float(point.area), float(point.thrust), float(point.drag),
                    float(point.servo_torque_required)))
    return out


def timed(function, repeats: int) -> np.ndarray:
    samples = []
    for _ in range(repeats):
        start = time.perf_counter()
        function()
        samples.append(time.perf_counter() - start)
    return np.array(samples)


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument('--batch', type=int, default=1_000_000)
    parser.add_argument('--repeats', type=int, default=7)
    args = parser.parse_args()
    geometry = load_geometry()
    table = ModelTable(geometry)
    rng = np.random.default_rng(0)
    thetas = rng.uniform(0.0, math.pi / 2, args.batch)

    def batched_exact():
        point = evaluate(geometry, thetas, 20.0, 0.1)
        return point.area, point.thrust, point.drag, point.servo_torque_required

    def batched_table():
        area, thrust, drag = table.forces(thetas, 20.0, 0.1)
        return area, thrust, drag, np.interp(thetas, table.grid, table.torque)

    loop_n = 2000
    loop = timed(lambda: loop_reference(geometry, thetas[:loop_n], 20.0), 3) / loop_n
    exact = timed(batched_exact, args.repeats) / args.batch
    tab = timed(batched_table, args.repeats) / args.batch
    print(f'batch of {args.batch} servo angles -> area, thrust, drag, torque')
    print(f'  {"method":<28} {"evals/s (median)":>18} {"us/eval p50":>12} {"vs loop":>9}')
    for name, per in (('python loop (reference)', loop), ('numpy exact', exact),
                      ('numpy table', tab)):
        print(f'  {name:<28} {1 / np.median(per):>18,.0f} {np.median(per) * 1e6:>12.3f} '
              f'{np.median(loop) / np.median(per):>8.0f}x')

    single = []
    points = thetas[:20000].tolist()
    for theta in points:
        start = time.perf_counter()
        table.scalar_forces(theta, 20.0, 0.1)
        single.append(time.perf_counter() - start)
    single_exact = []
    for theta in points[:2000]:
        start = time.perf_counter()
        evaluate(geometry, theta, 20.0, 0.1)
        single_exact.append(time.perf_counter() - start)
    single, single_exact = np.array(single) * 1e6, np.array(single_exact) * 1e6
    print('single evaluation latency (us)')
    print(f'  table scalar_forces: p50 {np.median(single):.2f}  p99 '
          f'{np.percentile(single, 99):.2f}')
    print(f'  exact evaluate():    p50 {np.median(single_exact):.2f}  p99 '
          f'{np.percentile(single_exact, 99):.2f}')

    pair = []
    for theta in points[:2000]:
        start = time.perf_counter()
        estimate_pair(geometry, (theta, theta / 2), (5.0, -2.0), (0.1, 0.1))
        pair.append(time.perf_counter() - start)
    pair = np.array(pair) * 1e3
    print('estimator model cost per message (both sides, estimate_pair), against the 20 ms '
          'command period')
    print(f'  p50 {np.median(pair):.3f} ms  p99 {np.percentile(pair, 99):.3f} ms  '
          f'({20 / np.median(pair):.0f}x under the period)')
    tabled, body = [], SwimmingBody(geometry)
    for theta in points[:2000]:
        start = time.perf_counter()
        estimate = table_estimate_pair(table, (theta, theta / 2), (5.0, -2.0), body.flows(0.1))
        body.step(0.02, estimate.left['thrust'] - estimate.left['drag'],
                  estimate.right['thrust'] - estimate.right['drag'], 0.1)
        tabled.append(time.perf_counter() - start)
    tabled = np.array(tabled) * 1e3
    print('the same on the table, as the estimator does it per message (the flows from its '
          'dead-reckoned body, table_estimate_pair, the body step)')
    print(f'  p50 {np.median(tabled) * 1e3:.1f} us  p99 {np.percentile(tabled, 99) * 1e3:.1f} us'
          f'  ({np.median(pair) / np.median(tabled):.0f}x faster than estimate_pair)')

    check = thetas[:200000]
    exact_point = evaluate(geometry, check, 20.0, 0.1)
    area, thrust, _ = table.forces(check, 20.0, 0.1)
    torque = np.interp(check, table.grid, table.torque)
    exact_torque = membrane_state(geometry, check).torque_required
    print('table interpolation error (max over 200000 random angles)')
    area_error = np.abs(area - exact_point.area)
    relative = np.max(area_error / np.maximum(exact_point.area, 1e-4))
    print(f'  area {np.max(area_error) * 1e4:.2e} cm^2 (relative {relative:.1e}), '
          f'thrust {np.max(np.abs(thrust - exact_point.thrust)):.2e} N, '
          f'torque {np.max(np.abs(torque - exact_torque)):.2e} N*m')


if __name__ == '__main__':
    main()
