"""The node shell's lockstep protocol (drive_ros.node.StageNode), driven by hand: samples
handed to ``_on_input`` as the subscriptions would, no spinning, no peers.

The messages are those of the composed (single-process, per-stage) run of the speed-step
scenario; a node fed them must step the same periods with the same inputs and publish the
composed run's outputs, whatever order the samples come in (a sample for a later period
is filed, not acted on), and a lost input must be handled as the protocol says.
"""

import random
from collections import defaultdict

import pytest
import rclpy
from rclpy.context import Context
from rclpy.parameter import Parameter

from drive_rig import procs, scenarios
from drive_rig.composed import ComposedRun
from drive_rig.graph import params_document
from drive_ros.main import node_shell
from drive_ros.node import ERROR

N = 12   # periods


@pytest.fixture(scope="module")
def context():
    did = procs.free_domain_id()
    ctx = Context()
    rclpy.init(context=ctx, domain_id=did)
    yield ctx
    rclpy.shutdown(context=ctx)
    procs.release_domain_id(did)


@pytest.fixture(scope="module")
def composed():
    """The scenario, its parameter file and every message of N periods by (key, stamp)."""
    sc = scenarios.make("speed_step", duration=N * 1e-4, dt=1e-4)
    msgs = {}
    ComposedRun(sc.stages(), fused=False).run(sc.duration,
                                              sink=lambda key, t, v: msgs.setdefault((key, t), v))
    return sc, params_document(sc, record=False), msgs


def _node(context, sc, doc, name):
    """The scenario's node ``name`` in its own shell, recording its steps and publications."""
    stage_cls = sc.nodes[name].stage_class()

    class Recording(node_shell(stage_cls)):
        def step_stage(self, t_k, inputs):
            self.steps.append((self.k, t_k, dict(inputs)))
            return super().step_stage(t_k, inputs)

        def _publish_outputs(self, t_out, outputs):
            for key, values in outputs.items():
                self.sent[(key, t_out)] = values
            super()._publish_outputs(t_out, outputs)

    params = [Parameter(k, value=v) for k, v in doc[f"/{name}"]["ros__parameters"].items()]
    node = Recording(stage_cls, node_name=name, context=context, parameter_overrides=params)
    node.steps, node.sent = [], {}
    node.ready = True          # as _on_tick sets it once the peers are matched
    return node


def _samples(node, msgs, periods):
    """The samples ``node`` subscribes to, for its ``periods``, in protocol order."""
    keys = [i.key for i in node.inputs]
    dt = node.stage.dt_ns
    return [(key, k * dt, msgs[(key, k * dt)]) for k in periods for key in keys if (key, k * dt) in msgs]


def _feed(node, samples):
    for key, t_ns, values in samples:
        node._on_input(key, t_ns, values)


def _expected_sent(node, msgs, steps):
    dt = node.stage.dt_ns
    lead = dt if node.stage.leading else 0
    return {(key, k * dt + lead): msgs[(key, k * dt + lead)] for k in steps for key in node.stage.OUTPUTS
            if (key, k * dt + lead) in msgs}


@pytest.mark.parametrize("name", ["plant", "controller", "supervisor", "load_torque_observer"])
def test_a_node_steps_the_composed_runs_periods_in_any_arrival_order(context, composed, name):
    sc, doc, msgs = composed
    runs = []
    for seed in (None, 1, 2):
        node = _node(context, sc, doc, name)
        try:
            samples = _samples(node, msgs, range(N))
            if seed is not None:
                rng = random.Random(seed)
                if node.master:
                    rng.shuffle(samples)          # the master's periods are k dt: any order
                else:
                    # a reactive node's periods are its primary input's stamps, in order:
                    # the other inputs come early or late around them
                    prim = [s for s in samples if s[0] == node.primary]
                    rest = [s for s in samples if s[0] != node.primary]
                    rng.shuffle(rest)
                    samples = []
                    for p in prim:
                        samples.append(p)
                        n = rng.randrange(4)
                        samples.extend(rest[:n])
                        del rest[:n]
                    samples.extend(rest)
            _feed(node, samples)
            assert node.health[0] != ERROR and not node.lost
            assert node.k == N and [(k, t) for k, t, _ in node.steps] == [(k, k * node.stage.dt_ns)
                                                                          for k in range(N)]
            # the composed run's outputs, stamped as it stamps them
            assert node.sent == _expected_sent(node, msgs, range(N))
            # the same inputs period by period (an optional one is used if it is there)
            optional = {i.key for i in node.inputs if i.optional}
            runs.append([(k, t, {key: v for key, v in inputs.items() if key not in optional})
                         for k, t, inputs in node.steps])
        finally:
            node.destroy_node()
    assert runs[1] == runs[0] and runs[2] == runs[0]


def test_a_lost_input_is_declared_after_the_timeout_and_welcomed_back(context, composed):
    sc, doc, msgs = composed
    node = _node(context, sc, doc, "plant")
    try:
        dt = node.stage.dt_ns
        by_key = defaultdict(dict)
        for key, t_ns, values in _samples(node, msgs, range(N)):
            by_key[key][t_ns] = values
        keys = [i.key for i in node.inputs]
        assert "load_torque_command" in keys
        # periods 0..2 complete, the other inputs of periods 3 and 4 early (filed); from
        # period 3 on the load command stays away
        _feed(node, [(key, t, by_key[key][t]) for t in (0, dt) for key in keys])
        early = [(key, t, by_key[key][t]) for t in (2 * dt, 3 * dt, 4 * dt) for key in keys
                 if key != "load_torque_command" and (t > 2 * dt or key == "protection_limits")]
        _feed(node, early)
        assert node.k == 2
        _feed(node, [(key, 2 * dt, by_key[key][2 * dt]) for key in keys if key != "protection_limits"])
        assert node.k == 3 and node.wait_started[1] == ("load_torque_command",)
        node._on_tick()                      # not yet timed out: still waiting
        assert node.k == 3 and not node.lost
        started, missing = node.wait_started
        node.wait_started = (started - 1e3, missing)   # as if input_timeout had passed
        node._on_tick()
        assert node.lost == {"load_torque_command"} and node.health[0] == ERROR
        assert "load_torque_command" in node.health[1]
        # periods 3 and 4 stepped with the stage's safe default (None) for the lost input
        assert [(k, inputs["load_torque_command"]) for k, _, inputs in node.steps[3:]] == [(3, None),
                                                                                            (4, None)]
        assert node.k == 5
        # the input is back: filed, no longer lost, and period 5 steps with it
        node._on_input("load_torque_command", 5 * dt, by_key["load_torque_command"][5 * dt])
        assert not node.lost and node.k == 5
        _feed(node, [(key, 5 * dt, by_key[key][5 * dt]) for key in keys if key != "load_torque_command"])
        load_5 = by_key["load_torque_command"][5 * dt]
        assert node.k == 6 and node.steps[-1][2]["load_torque_command"] == load_5
    finally:
        node.destroy_node()


def test_the_master_stops_at_its_duration(context, composed):
    sc, doc, msgs = composed
    node = _node(context, sc, doc, "plant")
    try:
        assert node._end_ns == N * node.stage.dt_ns
        _feed(node, _samples(node, msgs, range(N + 3)))
        assert node.finished and node.k == N and "finished" in node.health[1]
    finally:
        node.destroy_node()


def test_an_input_that_delivered_samples_counts_as_published_for_readiness(context, composed):
    """A replay player may publish its whole bag and exit before the node's start-up tick:
    the samples it delivered show that the input had its publisher."""
    sc, doc, msgs = composed
    node = _node(context, sc, doc, "load_torque_observer")
    try:
        node.ready = False
        node.expected = {key: 0 for key in node.expected}   # no reader needed for the outputs
        assert not node._check_ready()                      # nobody publishes its inputs
        samples = _samples(node, msgs, range(3))
        _feed(node, [s for s in samples if s[0] == node.primary])
        assert not node._check_ready() and node.k == 0      # the other input never came
        _feed(node, [s for s in samples if s[0] != node.primary])
        assert node._check_ready() and node.k == 0          # not stepped before it is ready
        node._on_tick()
        assert node.ready and node.k == 3                   # the backlog, at once
    finally:
        node.destroy_node()
