"""The momentum helpers on a reference robot from example-robot-data agree with an independent computation."""

from __future__ import annotations

import example_robot_data as erd  # noqa: E402  (example-robot-data-loaders, the test extra)
import numpy as np
import pinocchio as pin
import pytest

from kangaroo_pin.momentum import (
    centroidal_map,
    centroidal_map_time_variation,
    centroidal_momentum,
    centroidal_momentum_bias,
    centroidal_momentum_from_bodies,
)


@pytest.mark.parametrize("name", ["solo12", "bolt"])
def test_reference_robot_momentum(name):
    robot = erd.load(name)
    model = robot.model
    data = model.createData()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        v = rng.normal(size=model.nv)
        h = centroidal_momentum(model, data, q, v)
        assert np.allclose(centroidal_map(model, data, q) @ v, h, atol=1e-12)
        assert np.allclose(centroidal_momentum_from_bodies(model, data, q, v), h, atol=1e-10)
        # linear momentum is total mass times COM velocity
        pin.centerOfMass(model, data, q, v)
        assert np.allclose(h[:3], pin.computeTotalMass(model) * data.vcom[0], atol=1e-12)
        # dh_G/dt along q(t) = q + v t + a t^2/2 by central differences = A_G a + dA_G v = A_G a + bias
        a = rng.normal(size=model.nv)
        eps = 1e-6

        def h_at(t, q=q, v=v, a=a):
            return centroidal_momentum(model, data, pin.integrate(model, q, v * t + 0.5 * a * t * t), v + a * t)

        hdot = (h_at(eps) - h_at(-eps)) / (2 * eps)
        scale = max(1.0, np.abs(hdot).max())
        A = centroidal_map(model, data, q)
        assert np.allclose(A @ a + centroidal_map_time_variation(model, data, q, v) @ v, hdot, atol=1e-6 * scale)
        assert np.allclose(A @ a + centroidal_momentum_bias(model, data, q, v), hdot, atol=1e-6 * scale)
