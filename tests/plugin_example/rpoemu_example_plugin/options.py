"""The noisy backend's command-line options, apart from the backend: its
``rpoemu.backend_options`` entry point names this module, which imports nothing heavy, so
``rpoemu run --help`` lists them without loading the simulated plant."""

from __future__ import annotations

from rpoemu.backend.options import BackendOptions, Option
from rpoemu.cli_args import Number


class NoisyOptions(BackendOptions):
    title = "noisy sim (--backend noisy_sim, from rpoemu-example-plugin)"
    arguments = (
        Option("--noise-std-m", dict(type=Number(float, gt=0, unit="m"), metavar="M",
                                     help="standard deviation of the base x, y measurement "
                                     "noise (default 1e-4)")),
        Option("--noise-seed", dict(type=Number(int, ge=0), metavar="N",
                                    help="the noise's seed (default 0)")),
    )

    def metadata(self, request) -> dict[str, str]:
        return {"noise_std_m": f"{request.backend_args.get('noise_std_m') or 1e-4:g}"}
