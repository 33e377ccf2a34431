"""The rest watch (procedures/rest_watch.py) and its fit: the rest of a spring-back found from
its readings within the standard error the fit reports, and a watch that meets the travel's
end stopped with the limit's error."""

import dataclasses

import numpy as np
import pytest

from nanopos_cli.backends.factory import open_stage
from nanopos_cli.control.rest import RestModel, decide, fit_rest
from nanopos_cli.errors import LimitError
from nanopos_cli.procedures.rest_watch import watch_rest


def test_a_watch_past_the_travel_limit_stops_the_drive(paper):
    """A pulse that leaves the stage coasting 20 nm short of the travel's end: the watch's
    hold stops with the limit's error and the drive off."""
    st = open_stage(paper, "sim", 0)
    st.pulse(342.5, 0.05, None)
    x = st.true_position()
    model = RestModel(paper, observe_s=4.0, at_m=x)
    sb = model.after_pulse(342.5, 0.05)
    st.limits = dataclasses.replace(st.limits, travel_max_m=x + 20e-9)
    with pytest.raises(LimitError, match="travel limit"):
        watch_rest(st, model, sb, st.now(), x, 10e-9, 1.4e-9, 4.0, 1e-3)
    assert st.true_position() > x + 20e-9 and st._force == 0.0


def test_the_fit_finds_the_rest_within_its_standard_error(paper):
    """Readings of the model's own spring-back (amplitude scaled, as friction scatter scales
    it), with the paper sensor's noise and quantiser: the fitted rest within 4 standard errors
    of the true rest once 0.3 s are read, the fit consistent, and the rule stops there."""
    model = RestModel(paper, observe_s=4.0)
    rng = np.random.default_rng(7)
    q = paper.sensor.resolution
    for force, width, scale in ((342.5, 0.004, 1.1), (-342.5, 0.03, 0.9), (342.5, 0.12, 1.0)):
        sb = model.after_pulse(force, width)
        tau = np.arange(1, 3001) * 1e-3
        x_rest = 5e-9
        x = np.rint((x_rest + scale * sb.amplitude_m * sb.y(tau)
                     + rng.normal(0, paper.sensor.noise_rms, tau.size)) / q) * q
        for n in (300, 1000, 3000):
            est = fit_rest(sb, tau[:n], x[:n], model.reading_sd_m)
            assert est.consistent and est.samples == n
            assert abs(est.position_m - x_rest) <= 4 * est.se_m, (width, n)
        assert est.se_m < 0.5e-9
        assert decide(est, x_rest, 10e-9, 1.4e-9) == "stop"
        assert decide(est, x_rest + 30e-9, 10e-9, 1.4e-9) == "pulse"
