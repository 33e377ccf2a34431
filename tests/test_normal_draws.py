"""physics/normal_draws.py: numpy's normal draws compiled are numpy's, value for value, and
leave the Generator where numpy would."""

import numpy as np

from nanopos_cli.physics import normal_draws


def test_the_compiled_draws_are_numpys():
    """2 million values in blocks as the sensor draws them (tails and wedges included), both
    on numpy's state in memory and through its ``state``; numpy goes on where they end."""
    assert normal_draws.usable()
    for how in ("memory", "state"):
        ours, ref = np.random.default_rng([11, 0x5E45]), np.random.default_rng([11, 0x5E45])
        stream = normal_draws.Stream(ours)
        if how == "memory":
            assert stream.view is not None          # numpy's layout, as checked
        got = np.empty(2_000_000)
        for a in range(0, got.size, 4096):
            block = got[a:a + 4096]
            stream.draw(block, 3e-9) if how == "memory" else \
                normal_draws.draw(ours, block, 3e-9)
        want = ref.normal(0.0, 3e-9, got.size)
        np.testing.assert_array_equal(got, want)
        assert np.sum(np.abs(want) > normal_draws.NOR_R * 3e-9) > 300      # the tails ran
        np.testing.assert_array_equal(ours.normal(size=1000), ref.normal(size=1000))


def test_other_bit_generators_draw_with_numpy():
    rng, ref = np.random.Generator(np.random.MT19937(5)), np.random.Generator(np.random.MT19937(5))
    out = np.empty(1000)
    normal_draws.Stream(rng).draw(out, 2.0)
    np.testing.assert_array_equal(out, ref.standard_normal(1000) * 2.0)
