"""One run of the defense mission: builds the world and runs the SimPy loop.

The run owns its random streams (:class:`duavnet.rng.RunRandom`); its result
is a flat record (see :mod:`duavnet.record`) and, optionally, a trace.
"""

from __future__ import annotations

import gc
import math
import time
import types
from collections import deque
from collections.abc import Callable
from heapq import heappop, heappush
from pathlib import Path
from typing import Any, TextIO

import numpy as np
import simpy
from simpy.core import NORMAL, URGENT, EmptySchedule, StopSimulation
from simpy.events import EventPriority

from duavnet.collector import fewer_collections
from duavnet.config import Config
from duavnet.deployment import deploy
from duavnet.kinematics import Kinematics
from duavnet.monitor import Monitor
from duavnet.muav import BEHAVIOURS
from duavnet.network import Network
from duavnet.node import Node
from duavnet.plugins import make_channel, observer_classes
from duavnet.rng import RunRandom


class _Call:
    """A timed callback for :meth:`CountingEnvironment.call_later` that is no plain function.

    :meth:`CountingEnvironment.run` and :meth:`~CountingEnvironment.step` call
    ``fn(self)`` when it comes up; it never fails and has no other callbacks,
    so none of an event's bookkeeping is needed.
    """

    __slots__ = ("fn",)

    def __init__(self, fn: Callable[[Any], None]) -> None:
        self.fn = fn


#: Callback types queued as they are (no :class:`_Call` wrapper); the loop calls them with None.
_FUNC = types.FunctionType
_METH = types.MethodType


def _wrap(fn: Callable[[Any], None]) -> Any:
    """What goes into the queue for ``fn``: itself if it is a plain function or method."""
    t = type(fn)
    return fn if t is _FUNC or t is _METH else _Call(fn)


class CountingEnvironment(simpy.Environment):
    """A SimPy environment that counts processed events.

    :meth:`run` processes the events in exactly the order of
    :meth:`simpy.Environment.run` (time, priority, then scheduling order),
    with the stepping inlined; :meth:`call_later` schedules a plain callback
    in that same order, as ``env.timeout(delay)`` with one callback would.
    Every queue entry is ``(time, priority, id, event or callback, argument)``:
    the ids are unique, so the entries order as SimPy's four-tuples do.
    """

    def __init__(self) -> None:
        super().__init__()
        self.events_processed = 0
        #: Per-run state shared by periodic loops that batch their wake-ups.
        self.shared: dict[Any, Any] = {}
        self._lane: deque[tuple[Any, ...]] = deque()
        self._lane_delay = math.nan  # no lane until use_lane()
        self._lane2: deque[tuple[Any, ...]] = deque()
        self._lane2_delay = math.nan  # no second lane until use_second_lane()
        #: The UAVs of the run it serves (the collector's threshold in :meth:`run`; 0: none known).
        self.swarm_size = 0

    def use_lane(self, delay: float) -> None:
        """Queue the callbacks of :meth:`call_later` with exactly ``delay`` in a FIFO lane.

        Entries of one delay come in the order of their time, priority and id
        (the clock never goes back, rounding is monotonic and ids grow), so a
        first-in first-out lane holds them sorted, without the heap's work;
        :meth:`run` and :meth:`step` take the smaller of the heap's and the
        lane's first entry, the same order as one heap. The lane's delay is
        set once (the network's constant latency): a later, different delay
        is ignored (its callbacks go to the heap), as the lane would no longer
        be sorted; so is a delay equal to the second lane's (its callbacks go
        to that lane), so that the two lanes never share a delay.
        """
        if self._lane_delay != self._lane_delay and delay != self._lane2_delay:  # NaN: not set
            self._lane_delay = float(delay)

    def use_second_lane(self, delay: float) -> None:
        """A second FIFO lane, as :meth:`use_lane`'s, for the callbacks with exactly ``delay``.

        For a periodic loop of every node (the beacon interval): with a large
        swarm its thousands of pending wake-ups would fill the heap, whose
        every push and pop then costs more. Set once; a delay equal to the
        first lane's is ignored.
        """
        if self._lane2_delay != self._lane2_delay and delay != self._lane_delay:
            self._lane2_delay = float(delay)

    @property
    def lane_delay(self) -> float:
        """The delay of the FIFO lane (:meth:`use_lane`), NaN while there is none."""
        return self._lane_delay

    def call_in_lane(self, fn: Callable[[Any], None], arg: Any) -> None:
        """``call_later(lane_delay, fn, arg)`` for a plain function or method ``fn``, unchecked.

        For a caller that checked once that its delay is :attr:`lane_delay`
        (the network's constant latency): the entry :meth:`call_later` would
        make, without its checks.
        """
        self._lane.append((self._now + self._lane_delay, NORMAL, next(self._eid), fn, arg))

    def lane_writer(self) -> tuple[Callable[[tuple[Any, ...]], None], Any]:
        """The lane's ``append`` and the id counter: :meth:`call_in_lane` without the call.

        One reason: the network queues every unicast in the lane; it makes
        the entry :meth:`call_in_lane` makes, ``(now + lane_delay, NORMAL,
        next(ids), fn, arg)``, and appends it itself (a method call less per
        message).
        """
        return self._lane.append, self._eid

    @property
    def second_lane_delay(self) -> float:
        """The delay of the second FIFO lane (:meth:`use_second_lane`), NaN while there is none."""
        return self._lane2_delay

    def call_in_second_lane(self, fn: Callable[[Any], None], arg: Any) -> None:
        """``call_later(second_lane_delay, fn, arg)`` for a plain function or method, unchecked.

        One reason: every node's beacon loop schedules its next wake-up once a
        beacon interval with this delay; a caller that checked once that its
        delay is :attr:`second_lane_delay` gets the entry :meth:`call_later`
        would make (the lanes never share a delay: :meth:`use_lane`).
        """
        self._lane2.append((self._now + self._lane2_delay, NORMAL, next(self._eid), fn, arg))

    def second_lane_writer(self) -> tuple[Callable[[tuple[Any, ...]], None], Any]:
        """:meth:`lane_writer` of the second lane (every node's beacon wake-ups)."""
        return self._lane2.append, self._eid

    def _next_lane(self) -> deque[tuple[Any, ...]] | None:
        """The lane whose first entry is the smaller of the two lanes' first entries, or None."""
        lane, lane2 = self._lane, self._lane2
        if lane:
            return lane2 if lane2 and lane2[0] < lane[0] else lane
        return lane2 if lane2 else None

    def peek(self) -> float:
        """The time of the next event (the heap's or a lane's), or infinity."""
        queue, lane = self._queue, self._next_lane()
        if lane is not None and (not queue or lane[0] < queue[0]):
            return lane[0][0]
        return queue[0][0] if queue else simpy.core.Infinity

    def schedule(self, event: simpy.Event, priority: EventPriority = NORMAL,
                 delay: Any = 0) -> None:
        """Schedule a SimPy ``event``, as :meth:`simpy.Environment.schedule` (entry of five)."""
        heappush(self._queue, (self._now + delay, priority, next(self._eid), event, None))

    def call_later(self, delay: float, fn: Callable[[Any], None], arg: Any = None) -> None:
        """Call ``fn(arg)`` after ``delay`` ticks (a NORMAL-priority timed event).

        Ordered as ``env.timeout(delay)`` with one callback would be. A plain
        function or method is queued as it is, with ``arg``; anything else
        callable is wrapped and called with a stand-in event (it takes no
        ``arg``). The argument lets a caller hand a callback its data without
        a closure per call (the network's unicasts).
        """
        if delay < 0:
            raise ValueError(f"Negative delay {delay}")
        t = type(fn)  # == _wrap(fn), without the call
        if t is not _FUNC and t is not _METH:
            if arg is not None:
                raise TypeError("call_later passes an argument to plain functions and methods only")
            fn = _Call(fn)
        if delay == self._lane_delay:
            self._lane.append((self._now + delay, NORMAL, next(self._eid), fn, arg))
        elif delay == self._lane2_delay:
            self._lane2.append((self._now + delay, NORMAL, next(self._eid), fn, arg))
        else:
            heappush(self._queue, (self._now + delay, NORMAL, next(self._eid), fn, arg))

    def call_soon(self, fn: Callable[[Any], None]) -> None:
        """Call ``fn(None)`` now, before NORMAL events (as a process is initialised)."""
        heappush(self._queue, (self._now, URGENT, next(self._eid), _wrap(fn), None))

    def step(self) -> None:
        """Process the next event and count it."""
        self.events_processed += 1
        queue, lane = self._queue, self._next_lane()
        if lane is not None and (not queue or lane[0] < queue[0]):
            self._now, _, _, event, arg = lane.popleft()
        elif queue:
            self._now, _, _, event, arg = heappop(queue)
        else:
            raise EmptySchedule
        t = type(event)
        if t is _FUNC or t is _METH:
            event(arg)
            return
        if t is _Call:
            event.fn(event)
            return
        self._fire(event)

    def _fire(self, event: simpy.Event) -> None:
        """Run a SimPy event's callbacks; raise its failure if nobody defused it."""
        callbacks, event.callbacks = event.callbacks, None
        try:
            for callback in callbacks:
                callback(event)
        except StopSimulation:
            event.callbacks = callbacks[callbacks.index(callback) + 1:]
            self.schedule(event, EventPriority(-1))  # resume first
            raise
        if not event._ok and not hasattr(event, "_defused"):
            exc = type(event._value)(*event._value.args)
            exc.__cause__ = event._value
            raise exc

    def run(self, until: Any = None) -> Any:
        """Like :meth:`simpy.Environment.run`, with the event loop inlined."""
        if until is not None:
            if not isinstance(until, simpy.Event):
                at = until if isinstance(until, int) else float(until)
                if at <= self._now:
                    raise ValueError(
                        f"until ({at}) must be greater than the current simulation time")
                until = simpy.Event(self)
                until._ok = True
                until._value = None
                self.schedule(until, URGENT, at - self._now)
            elif until.callbacks is None:
                return until.value
            until.callbacks.append(StopSimulation.callback)
        queue, lane, lane2 = self._queue, self._lane, self._lane2
        pop, fire = heappop, self._fire
        count = 0
        gc_saved = fewer_collections(self.swarm_size)
        try:
            while True:
                # the smallest first entry of heap and lanes: the order of one heap
                if lane or lane2:
                    first = lane2 if not lane or (lane2 and lane2[0] < lane[0]) else lane
                    entry = pop(queue) if queue and queue[0] < first[0] else first.popleft()
                elif queue:
                    entry = pop(queue)
                else:
                    break
                self._now, _, _, event, arg = entry
                count += 1
                t = type(event)
                if t is _FUNC or t is _METH:
                    event(arg)
                    continue
                if t is _Call:
                    event.fn(event)
                    continue
                fire(event)
        except StopSimulation as stop:
            return stop.args[0]
        finally:
            self.events_processed += count
            gc.set_threshold(*gc_saved)
        if until is not None:
            raise RuntimeError(
                f'No scheduled events left but "until" event was not triggered: {until}')
        return None


class EventTally:
    """Per event kind, how many the run recorded and the time of the first.

    One reason: the cluster observer needs only these of the event log, so a
    run that keeps no log (:class:`Simulation` with ``keep_events=False``)
    still has them; they are what a scan of the kept log would count.
    """

    __slots__ = ("counts", "first")

    def __init__(self) -> None:
        self.counts: dict[str, int] = {}
        self.first: dict[str, float] = {}

    def add(self, t: float, kind: str) -> None:
        """Count one event of ``kind`` at time ``t`` (times never decrease)."""
        c = self.counts.get(kind)
        if c is None:
            self.first[kind] = t
            self.counts[kind] = 1
        else:
            self.counts[kind] = c + 1


class Simulation:
    """The world of one run.

    Args:
        cfg: Validated configuration.
        trace: Record a trace (positions and roles every ``sim.trace_every`` steps).
        keep_events: Keep the protocol and fault event log (:attr:`events`).
            False keeps only its :attr:`event_tally` (a large swarm's log grows
            by hundreds of entries a tick), unless a trace is recorded (its
            events file) or an observer has ``reads_events``; the record is
            the same either way.

    Attributes:
        n: Number of dUAVs; the mUAV has kinematics index ``n``.
        events: The event log, ``(time, kind, node, detail)`` in time order;
            None when it is not kept.
        event_tally: The number of events of each kind and the first one's time.
    """

    def __init__(self, cfg: Config, trace: bool = False, keep_events: bool = True) -> None:
        self.cfg = cfg
        self.random = RunRandom(cfg.sim.seed)
        self.env = CountingEnvironment()
        n = cfg.swarm.n_duavs
        self.n = n
        self.zone = np.asarray(cfg.zone.size, dtype=float)
        self._zone_l = self.zone.tolist()
        sw, mu = cfg.swarm, cfg.muav
        k = mu.count  # intruders: kinematics indices n .. n + k - 1 (duavnet.intruders)
        self.env.swarm_size = n + k  # the collector's threshold while the loop runs
        self.kin = self._build_kinematics(n, k)
        self.events: list[tuple[float, str, int, dict[str, Any]]] | None = []
        self.event_tally = EventTally()
        self.fault_schedule = None
        if cfg.faults:
            from duavnet.faults import FaultSchedule

            self.fault_schedule = FaultSchedule(self.env, cfg.faults, kill=self.kill,
                                                event=self.record_event)
        self.network = Network(self.env, self.kin, make_channel(cfg.channel, self.random.channel),
                               n, self.fault_schedule)
        self.monitor = Monitor(self.env, cfg.monitor, self.kin, n, self.random.monitor)
        self.muav = BEHAVIOURS.get(mu.behaviour)(cfg, self.random.muav)
        if self.muav.steers_clear:  # it avoids the dUAVs itself (duavnet.muav)
            self.kin.steers_clear = n if k == 1 else list(range(n, n + k))  # type: ignore
        if sw.avoidance == "steer":  # the dUAVs steer clear of the intruders too
            self.kin.steer_from = (n, list(range(n, n + k)))
        #: The intruders of ``muav.count > 1`` (:mod:`duavnet.intruders`); None for one.
        self.intruders = None
        if k > 1:
            from duavnet.intruders import Intruders

            self.intruders = Intruders(self)
        self.nodes = [Node(self, i) for i in range(n)]
        self.observers = [cls(self) for cls in observer_classes()]  # duavnet.plugins.OBSERVERS
        if self.intruders is not None:
            from duavnet.intruders import IntrudersObserver

            self.observers.append(IntrudersObserver(self))
        if not (keep_events or trace or any(getattr(o, "reads_events", False)
                                            for o in self.observers)):
            self.events = None
        self.tracer = None
        if trace:
            from duavnet.trace import TraceRecorder

            self.tracer = TraceRecorder(self)
        self.success = False
        self.mission_time = float("nan")
        self._done = self.env.event()
        self._started = False
        self.wall_time_s = 0.0

    def _build_kinematics(self, n: int, k: int) -> Kinematics:
        """The kinematics of ``n`` dUAVs (indices ``0 .. n - 1``) and ``k`` intruders after them."""
        cfg = self.cfg
        sw, mu = cfg.swarm, cfg.muav
        if k == 1:
            start = np.asarray(cfg.zone.point_or_centre(mu.start), dtype=float)[None, :]
        else:
            from duavnet.intruders import intruder_starts

            start = intruder_starts(cfg, self.random)
        positions = np.vstack([deploy(cfg, self.random.deployment), start])
        return Kinematics(
            positions,
            eps=np.r_[np.full(n, sw.eps_d), np.full(k, mu.eps_m)],
            vmax=np.r_[np.full(n, sw.speed), np.full(k, mu.speed)],
            wobble_radius=np.r_[np.full(n, sw.wobble_radius), np.full(k, mu.wobble_radius)],
            wobble_frequency=np.r_[np.full(n, sw.wobble_frequency),
                                   np.full(k, mu.wobble_frequency)],
            body_radius=sw.body_radius,
            separation_c=sw.separation_c,
            horizon=cfg.sim.max_time,
            rng=self.random.wobble,
        )

    # ------------------------------------------------------------------ actions
    def kill(self, node_id: int) -> None:
        """Kill a dUAV: it stops sending, receiving and moving."""
        node = self.nodes[node_id]
        if node.alive:
            node.kill()
            self.kin.set_alive(node_id, False)
            self.record_event("killed", {"node": node_id})

    def record_event(self, kind: str, detail: dict[str, Any]) -> None:
        """Append a protocol or fault event (time, kind, node, detail) and count it."""
        t = self.env.now
        if self.events is not None:
            self.events.append((t, kind, int(detail.get("node", -1)), detail))
        self.event_tally.add(t, kind)

    def outside_zone(self) -> bool:
        """Whether the mUAV is outside the flight zone (several: every one, or escorted)."""
        if self.intruders is not None:
            return self.intruders.all_outside()
        x0, x1, x2 = self.kin.pos[self.n].tolist()
        z0, z1, z2 = self._zone_l
        return x0 < 0 or x1 < 0 or x2 < 0 or x0 > z0 or x1 > z1 or x2 > z2

    # ------------------------------------------------------------------ processes
    def _mobility(self):  # noqa: ANN202 - SimPy generator
        env, kin, n = self.env, self.kin, self.n
        dt = self.cfg.sim.dt
        max_time = self.cfg.sim.max_time
        desired = np.zeros((kin.m, 3))
        nodes = self.nodes
        network = self.network
        # positions change only at steps: a BEACON due before the next one may be
        # received ahead (Network._receive_ahead); the run ends at max_time
        network.lazy_before = min(env.now + dt, max_time)
        while True:
            yield env.timeout(dt)
            now = env.now
            network.lazy_before = min(now + dt, max_time)
            desired.fill(0.0)
            live = [node.mission for node in nodes if node.alive]
            kinds = {type(m) for m in live}
            if len(kinds) == 1:
                kinds.pop().forces(live, now, desired)
            else:  # mixed behaviours: one node at a time, in node order
                for m in live:
                    type(m).forces([m], now, desired)
            desired[n] = self.muav.force(now, kin, n)
            if self.intruders is not None:
                self.intruders.forces(now, desired)
            kin.step(now, dt, desired)
            for obs in self.observers:
                obs.observe(now)
            if self.tracer is not None:
                self.tracer.sample(now)
            if self.outside_zone() if self.intruders is None else self.intruders.exits(now):
                self.success = True
                self.mission_time = now
                self._done.succeed()
                return
            if network._crossing:  # BEACONs due before the next step: ahead, at once
                network.receive_crossing()

    def start(self) -> None:
        """Schedule the run's processes at time 0 without running the event loop.

        In this order: the trace's first sample, the fault schedule, the
        monitor, the intruders, every node (in node order) and the mobility
        step every ``sim.dt`` ticks. :meth:`run` calls it; a caller that
        drives ``env`` itself (``env.run(until=t)``, with ``t`` in ticks)
        calls it once instead of :meth:`run`, after it has replaced any
        node's mission (:meth:`duavnet.node.Node.set_mission`).

        Raises:
            RuntimeError: If the simulation was already started.
        """
        if self._started:
            raise RuntimeError("this simulation was already started")
        self._started = True
        env = self.env
        if self.tracer is not None:
            self.tracer.sample(0.0)
        if self.fault_schedule is not None:
            self.fault_schedule.start()
        use_second_lane = getattr(env, "use_second_lane", None)
        if use_second_lane is not None:  # every node's beacon wake-ups: a FIFO, not the heap
            use_second_lane(self.cfg.protocol.beacon_interval)
        env.process(self.monitor.process())
        if self.intruders is not None:
            self.intruders.start()
        for node in self.nodes:
            node.start()
        env.process(self._mobility())

    def run(self) -> dict[str, Any]:
        """Run until the mUAV leaves the zone or ``sim.max_time``; return the record."""
        from duavnet.record import build_record

        env = self.env
        t0 = time.perf_counter()
        self.start()
        limit = env.timeout(self.cfg.sim.max_time)
        env.run(until=env.any_of([self._done, limit]))
        self.wall_time_s = time.perf_counter() - t0
        return build_record(self)

    def write_trace(self, path: str | Path, record: dict[str, Any]) -> Path:
        """Write the trace recorded during :meth:`run` to Parquet."""
        if self.tracer is None:
            raise ValueError("this simulation was created without trace=True")
        return self.tracer.write(Path(path), record)


def run(cfg: Config, trace: str | Path | None = None,
        progress: bool | TextIO = False) -> dict[str, Any]:
    """Run one mission and return its flat record.

    Args:
        cfg: Validated configuration.
        trace: Optional Parquet path for the trace.
        progress: Draw a live bar (ticks, phase, time left at most) on stderr
            (True) or on the given stream; it never changes the record
            (:mod:`duavnet.progress`).

    Returns:
        The run record (see :func:`duavnet.record.build_record`).
    """
    if trace is not None:
        from duavnet.trace import check_trace_out

        check_trace_out(trace)  # a bad path fails before the run, not after it
    from duavnet.progress import run_progress

    bar = run_progress(cfg, progress)  # drawn before the world is built
    try:
        # nothing reads the event log of a run without a trace but the observers that say so
        sim = Simulation(cfg, trace=trace is not None, keep_events=False)
        if bar is not None:
            bar.attach(sim)
        record = sim.run()
    finally:
        if bar is not None:
            bar.close()
    if trace is not None:
        sim.write_trace(trace, record)
    return record
