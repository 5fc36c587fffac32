"""The worked example of docs/extending.md (a drag term added by a user) runs as printed there,
and its result follows the analytic decay u0 exp(-k t)."""

import re
from pathlib import Path

import jax

PAGE = Path(__file__).resolve().parent.parent / "docs" / "extending.md"


def test_the_drag_example_follows_the_analytic_decay():
    code = "\n".join(re.findall(r"```python\n(.*?)```", PAGE.read_text(), re.S))
    ns: dict = {}
    exec(compile(code, str(PAGE), "exec"), ns)
    measured, exact, k, t_end = ns["measured"], ns["exact"], ns["k"], ns["t_end"]
    dt = ns["result"].stats["dt_max"]
    # explicit Euler's first-order error -k^2 dt t / 2: measured -5.48e-4 against -5.57e-4
    # (dt = dt_max; the first steps are a little shorter); held to 1.5x the measured error
    err = measured / exact - 1.0
    assert err < 0 and abs(err) <= 1.5 * 5.48e-4, err
    assert abs(err) <= 1.5 * 0.5 * k**2 * dt * t_end

    # the new parameter is traced: d u / d k agrees with a central difference of the run
    scene, middle, simulate = ns["scene"], ns["middle"], ns["mps"].simulate

    def u_of(kk):
        st = simulate(scene, t_end, params=scene.params.replace(drag=kk)).state
        return st.velocity[middle, 0].mean()

    grad = float(jax.grad(u_of)(k))
    h = 1e-4 * k
    fd = float((u_of(k + h) - u_of(k - h)) / (2 * h))
    print(f"drag: u {measured:.6f} exact {exact:.6f}; du/dk AD {grad:.8e} FD {fd:.8e}")
    assert abs(grad - fd) <= 1e-6 * abs(fd)
