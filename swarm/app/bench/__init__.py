"""Benchmarks (``swarm bench ...``): JSON out, medians and tails measured in one run.

Benchmarks, not tests: this machine is shared and noisy, so targets are checked here, on
percentiles of many samples, and reported — never asserted in a timed unit test.

One module per family: :mod:`.control` (the control step, against :mod:`.naive`),
:mod:`.perception`, :mod:`.world`, :mod:`.e2e` (with the transport floor), :mod:`.load` (load and
scale: realtime swarms), :mod:`.quality` and :mod:`.makespan`; the scenarios they run in
:mod:`.scenarios`; the targets and their verdicts in :mod:`.targets`; the command line in
:mod:`.cli`. This package imports none of them, so that ``python -m swarm.app.bench.e2e`` (the
echo process) starts without the controller's dependencies.
"""
