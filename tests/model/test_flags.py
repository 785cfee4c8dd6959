"""One options object (lap_model.config.ReconstructOptions) and the flags both command lines share."""

import argparse
import dataclasses

import pytest

from lap_model.cli import reconstruct_parser
from lap_model.config import ReconstructOptions
from lap_model.flags import add_reconstruct_flags, flag_problem, options_from_flags
from lap_model.reconstruct import options_with


def _parse(*argv):
    return add_reconstruct_flags(argparse.ArgumentParser()).parse_args(list(argv))


def test_the_flags_default_to_the_options_defaults():
    assert options_from_flags(_parse()) == ReconstructOptions()
    cli = reconstruct_parser().parse_args(["a.jpg", "-o", "out"])
    assert options_from_flags(cli) == ReconstructOptions()
    assert (cli.asset, cli.weights) == ("face", None)


def test_the_flags_reach_the_options():
    args = _parse("-r", "64", "--no-detect", "--refine-steps", "3", "--no-collection-fit",
                  "--texture", "model", "--texture-size", "256", "--texture-denoise", "0", "--device", "cuda")
    assert options_from_flags(args) == ReconstructOptions(
        resolution=64, detect=False, refine_steps=3, collection_fit=False, texture="model", texture_size=256,
        texture_denoise=0.0, device="cuda",
    )  # fmt: skip


@pytest.mark.parametrize("argv,message", [
    (("--refine-steps", "-1"), "--refine-steps must be 0 or more, not -1"),
    (("--texture-size", "8"), "--texture-size must be 16 to 2048, not 8"),
    (("--texture-denoise", "9"), "--texture-denoise must be 0 to 8, not 9.0"),
])  # fmt: skip
def test_a_bad_flag_is_named(argv, message):
    assert flag_problem(_parse(*argv)) == message
    assert flag_problem(_parse()) is None


def test_keywords_override_the_options_and_a_misspelt_one_is_refused():
    base = ReconstructOptions(resolution=64, texture="model")
    assert options_with(base, {"texture_size": 256}) == dataclasses.replace(base, texture_size=256)
    assert options_with(None, {}) == ReconstructOptions()
    with pytest.raises(TypeError, match="'resolutoin'"):
        options_with(None, {"resolutoin": 64})
