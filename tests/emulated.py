"""An emulated device served on a pseudo-terminal from a thread of the test's process, so a
test can look at the device (what it executed, the force it applies); and a command's
``--json`` summary without the fields that differ between two runs of the same measurement."""
import threading
from contextlib import contextmanager

from nanopos_cli.backends.emulator import Device
from nanopos_cli.backends.emulator_server import PtyEndpoint, serve
from nanopos_cli.config.loading import load_profile

VOLATILE = {"planning_s", "run_dir", "wall_s", "samples_file", "plots", "profile_fragment_file",
            "augmented_model"}


@contextmanager
def emulator(stage="paper", **kw):
    """An emulated device served on a pty from a thread of this process (so a test can look
    at the device: what it executed, what force it applies)."""
    faults = kw.pop("faults", None)
    device = Device(load_profile(stage).model, faults=faults, **kw)
    endpoint = PtyEndpoint()
    stop = threading.Event()
    thread = threading.Thread(target=serve, args=(device, endpoint, stop), daemon=True)
    thread.start()
    try:
        yield endpoint.address, device
    finally:
        stop.set()
        thread.join(5)
        endpoint.close()


def strip(d):
    if isinstance(d, dict):
        return {k: strip(v) for k, v in d.items() if k not in VOLATILE}
    if isinstance(d, list):
        return [strip(v) for v in d]
    return d


