"""Cost of bimanual.Controller.step from Python, against the same controller stepped in Rust by
bimanual.run (kinematic engine, record="summary": the per-step cost of the Rust loop, which also
samples, records the summary and advances the engine), measured in the same run.

    python benches/bench_controller.py
"""

import time

import numpy as np

import bimanual


def best_per_call(fn, n, repeats=5):
    best = float("inf")
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(n)
        best = min(best, (time.perf_counter() - t0) / n)
    return best


def main():
    print(f"{'level':<13}{'step(t)':>12}{'step(t, q, qd)':>17}{'step_into':>12}{'run() per step':>17}"
          f"{'step(t) / run':>15}")
    for level in ("velocity", "acceleration", "position"):
        c = bimanual.Controller("paper-rmrc", level=level)
        dt = c.period_s

        def own(n):
            c.reset(c.initial_q)
            for k in range(n):
                c.step(k * dt)

        def measured(n):
            c.reset(c.initial_q)
            q, qd = np.array([c.initial_q["left"], c.initial_q["right"]]), np.zeros((2, 7))
            for k in range(n):
                cmd = c.step(k * dt, q=q, qd=qd)
                q, qd = cmd.q, cmd.qd

        def into(n):
            c.reset(c.initial_q)
            q, qd = np.zeros((2, 7)), np.zeros((2, 7))
            mq, mqd = np.array([c.initial_q["left"], c.initial_q["right"]]), np.zeros((2, 7))
            for k in range(n):
                c.step_into(k * dt, q, qd, q=mq, qd=mqd)
                mq[:], mqd[:] = q, qd

        def rust(n):
            bimanual.run("paper-rmrc", level=level, progress=False, record="summary")

        steps = 10_000
        py_own = best_per_call(own, 5000)
        py_measured = best_per_call(measured, 5000)
        py_into = best_per_call(into, 5000)
        rust_step = best_per_call(rust, 1) / steps
        print(f"{level:<13}{py_own * 1e6:>10.2f}µs{py_measured * 1e6:>15.2f}µs{py_into * 1e6:>10.2f}µs"
              f"{rust_step * 1e6:>15.2f}µs"
              f"{py_own / rust_step:>14.2f}x")


if __name__ == "__main__":
    main()
