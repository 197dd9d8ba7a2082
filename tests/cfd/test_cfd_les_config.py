"""The dynamic model's test-filter width ratio (a sensitivity option)."""

import dataclasses

import jax
import numpy as np
import pytest

from jaxdpi import cfd
from jaxdpi.cfd import _les
from jaxdpi.cfd import _staggered as st


def test_test_filter_ratio_must_exceed_one():
    cfg = cfd.periodic_box((8, 8, 8), 0.1, nu=0.01, dt=1e-3).config
    with pytest.raises(ValueError, match="test_filter_ratio"):
        dataclasses.replace(cfg, test_filter_ratio=1.0)


def test_default_ratio_is_two_and_the_ratio_reaches_the_coefficient():
    cfg = cfd.periodic_box((8, 8, 8), 0.1, nu=0.01, dt=1e-3).config
    keys = jax.random.split(jax.random.PRNGKey(3), 3)
    u = tuple(jax.random.normal(k, cfg.face_shape(d)) for d, k in enumerate(keys))
    c2 = {
        r: np.asarray(_les.lilly_coefficient(dataclasses.replace(cfg, test_filter_ratio=r), u)[0])
        for r in (2.0, 6.0**0.5)
    }
    default = np.asarray(_les.lilly_coefficient(cfg, u)[0])
    np.testing.assert_array_equal(default, c2[2.0])
    assert np.max(np.abs(c2[2.0] - c2[6.0**0.5])) > 1e-3 * np.max(np.abs(c2[2.0]))


@pytest.mark.parametrize(
    "bc",
    [
        (("periodic", "periodic"),) * 3,
        (("outlet", "wall"), ("wall", "wall"), ("periodic", "periodic")),
    ],
)
def test_test_filter_equals_the_padded_quarter_half_quarter_stencil(bc):
    """The slice-and-join filter gives the padded-ghost stencil bit for bit."""
    cfg = cfd.GasConfig(shape=(7, 5, 4), spacing=0.1, bc=bc)
    q = jax.random.normal(jax.random.PRNGKey(5), (2, *cfg.shape))
    expected = q
    for axis in range(3):
        p = st.pad_center(expected, axis + 1, st.scalar_sides(cfg, axis), 1)
        n = cfg.shape[axis]
        expected = 0.25 * st._take(p, axis + 1, 0, n) + 0.5 * st._take(p, axis + 1, 1, n + 1)
        expected = expected + 0.25 * st._take(p, axis + 1, 2, n + 2)
    np.testing.assert_array_equal(np.asarray(_les.filter_2delta(cfg, q)), np.asarray(expected))
