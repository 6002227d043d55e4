"""The hardware adapter's mapping flags are generated from MappingConfig."""

from __future__ import annotations

from hw_adapter.cli import MAPPING_FLAGS, build_parser
from hw_adapter.mapping import MappingConfig
from swarm.config.flags import config_values


def test_hw_adapter_mapping_flags_mirror_mapping_config() -> None:
    args = build_parser().parse_args(
        ["--id", "0", "--min-range-floor-m", "0.1", "--cmd-type", "twist"]
    )
    config = MappingConfig(**config_values(args, MAPPING_FLAGS))
    assert (config.min_range_floor_m, config.cmd_type) == (0.1, "twist")
    defaults = MappingConfig(
        **config_values(build_parser().parse_args(["--id", "0"]), MAPPING_FLAGS)
    )
    assert defaults == MappingConfig()
