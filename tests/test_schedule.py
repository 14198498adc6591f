"""The sweep scheduler of ``python -m retrospect.tables``: dependencies first, independent sweeps beside each other."""

from __future__ import annotations

import threading
import time
from dataclasses import replace
from pathlib import Path

import pytest

from retrospect.tables.plan import Job, PlanError
from retrospect.tables.schedule import Slots, SweepFailed, run_sweeps, settled, status, units


class Recorder:
    """A stand-in for running a job: records when each started and ended; jobs named ``fail*`` fail."""

    def __init__(self, seconds: float = 0.05):
        self.seconds, self.lock, self.spans, self.published = seconds, threading.Lock(), {}, []
        self.running = self.most_at_once = 0

    def run(self, job: Job) -> Path:
        with self.lock:
            self.running += 1
            self.most_at_once = max(self.most_at_once, self.running)
        start = time.monotonic()
        time.sleep(self.seconds)
        with self.lock:
            self.running -= 1
            self.spans[f"{job.into}/{job.name}"] = (start, time.monotonic())
        if job.name.startswith("fail"):
            raise RuntimeError("exit 1")
        return Path(job.into) / job.name

    def publish(self, job: Job, run_dir: Path) -> None:
        with self.lock:
            self.published.append(str(run_dir) + (" (again)" if job.again else ""))


def jobs_of(names: dict[str, list[str]], kinds: dict[str, str] | None = None):
    """Each sweep's job names, ``name < source`` for a job that reads another run (``source@N``: its ladder after N
    epochs); ``{seed}`` becomes the unit's seed."""

    def job(sweep: str, entry: str) -> Job:
        name, _, source = (part.strip() for part in entry.partition("<"))
        source, _, epochs = source.partition("@")
        return Job((kinds or {}).get(sweep, "train"), sweep, name, source=source, reads_epochs=int(epochs) if epochs else None)

    return lambda sweep, seed: [job(sweep, n.format(seed=seed)) for n in names[sweep]]


def test_a_sweep_waits_for_its_sources_while_independent_sweeps_run_beside_them():
    sweeps = {"converge": {}, "main": {"of": "converge"}, "blank": {"eval": [], "of": ["main"]}, "physics_av": {}}
    names = {"converge": ["seed=0"], "main": ["head=ret_c", "head=ret_s"], "blank": ["head=ret_c"], "physics_av": ["a", "b"]}
    rec = Recorder()
    run_sweeps(sweeps, [0], jobs_of(names), rec.run, rec.publish, cores=2)
    s = rec.spans
    assert min(s["main/head=ret_c"][0], s["main/head=ret_s"][0]) >= s["converge/seed=0"][1]
    assert s["blank/head=ret_c"][0] >= max(s["main/head=ret_c"][1], s["main/head=ret_s"][1])
    assert s["physics_av/a"][0] < s["converge/seed=0"][1]  # did not wait for the SUMO chain
    assert rec.most_at_once == 2  # never more than the slots
    assert sorted(rec.published) == sorted(f"{k}/{n}" for k, v in names.items() for n in v)


def test_each_seed_goes_on_once_its_own_baseline_is_done():
    sweeps = {"converge": {"seeds": "all"}, "main": {"of": "converge", "seeds": "all"}, "budget": {"of": "converge"},
              "blank": {"eval": [], "of": "main"}}  # fmt: skip
    graph = units(sweeps, [0, 1], lambda sweep: set())
    assert graph[("main", 1)] == [("converge", 1)] and graph[("budget", 0)] == [("converge", 0)]
    assert ("budget", 1) not in graph and graph[("blank", 1)] == [("main", 1)]
    # seed 1's baseline trains longer: seed 0's main and blank run meanwhile
    names = {"converge": ["seed={seed}"], "main": ["head=ret_c,seed={seed}"], "budget": ["rung"], "blank": ["b{seed}"]}
    rec = Recorder()
    slow = rec.run
    rec.run = lambda job: (time.sleep(0.3) if job.name == "seed=1" else None, slow(job))[1]
    run_sweeps(sweeps, [0, 1], jobs_of(names), rec.run, rec.publish, cores=2)
    s = rec.spans
    assert s["blank/b0"][1] < s["converge/seed=1"][1] and s["budget/rung"][1] < s["converge/seed=1"][1]
    assert s["main/head=ret_c,seed=1"][0] >= s["converge/seed=1"][1]


def test_slots_go_to_the_earlier_sweep_first():
    slots, order, gate = Slots(1), [], threading.Event()
    holder = threading.Thread(target=slots.run, args=((0,), 1, gate.wait))
    holder.start()
    time.sleep(0.05)
    waiters = [threading.Thread(target=slots.run, args=((p,), 1, order.append, p)) for p in [(5,), (2,), (9,)]]
    for w in waiters:
        w.start()
        time.sleep(0.02)
    gate.set()
    for t in [holder, *waiters]:
        t.join()
    assert order == [(2,), (5,), (9,)]


def test_a_job_of_two_threads_waits_for_two_free_cores_and_runs_alone():
    sweeps = {"converge": {}, "physics": {}, "physics_av": {}}
    rec = Recorder(0.05)
    plan = lambda sweep, seed: [Job("train", sweep, "seed=0", threads=2 if sweep == "converge" else 1)]  # noqa: E731
    run_sweeps(sweeps, [0], plan, rec.run, rec.publish, cores=2)
    (start, end), others = rec.spans["converge/seed=0"], [rec.spans[f"{s}/seed=0"] for s in ("physics", "physics_av")]
    assert all(e <= start or s >= end for s, e in others)  # nothing beside it
    # while it waits for a second core, a later one-core job does not overtake it
    slots, order, gate = Slots(2), [], threading.Event()
    holder = threading.Thread(target=slots.run, args=((0,), 1, gate.wait))
    holder.start()
    time.sleep(0.05)
    two = threading.Thread(target=slots.run, args=((1,), 2, order.append, "two cores"))
    one = threading.Thread(target=slots.run, args=((2,), 1, order.append, "one core"))
    for t in (two, one):
        t.start()
        time.sleep(0.05)
    assert order == []  # one core is free, but the two-core job is first in line
    gate.set()
    for t in (holder, two, one):
        t.join()
    assert order == ["two cores", "one core"]
    one_core = Slots(1)  # more threads than cores: it takes them all, and still runs
    assert one_core.run((0,), 2, lambda: "ran") == "ran" and one_core.free == 1


def test_a_failed_sweep_stops_its_dependants_only_and_every_failure_is_raised():
    sweeps = {"converge": {}, "main": {"of": "converge"}, "physics": {}}
    names = {"converge": ["fail_seed=0"], "main": ["head=ret_c"], "physics": ["cv"]}
    rec = Recorder(0.01)
    with pytest.raises(SweepFailed, match=r"converge/fail_seed=0: exit 1") as err:
        run_sweeps(sweeps, [0], jobs_of(names), rec.run, rec.publish, cores=1)
    assert "sweep 'main' seed 0 not run: sweep 'converge' seed 0" in str(err.value)
    assert "main/head=ret_c" not in rec.spans and rec.published == ["physics/cv"]


def test_a_dependency_listed_after_its_dependant_is_a_named_error():
    with pytest.raises(SweepFailed, match=r"sweep 'main' depends on \['converge'\], which come after it"):
        units({"main": {"of": "converge"}, "converge": {}}, [0], lambda sweep: set())
    # a source outside the plan (run earlier) is no dependency; an evaluation of it runs the seeds it finished
    assert units({"blank": {"eval": [], "of": "main"}}, [0, 1, 2], lambda sweep: {0, 2}) == {("blank", 0): [], ("blank", 2): []}


def test_a_sweep_pinned_to_seeds_runs_those_of_the_profile_and_depends_on_their_sources_only(caplog):
    sweeps = {"converge": {"seeds": "all"}, "buffer": {"of": "converge", "seeds": [2]}, "main": {"of": "converge"}}
    graph = units(sweeps, [0, 1, 2], lambda sweep: set())
    assert [u for u in graph if u[0] != "converge"] == [("buffer", 2), ("main", 0)]
    assert graph[("buffer", 2)] == [("converge", 2)]
    with caplog.at_level("INFO", logger="retrospect.tables"):
        assert ("buffer", 2) not in units(sweeps, [0], lambda sweep: set())  # a chain of seed 0 only
    assert "sweep buffer: its seeds [2] are none of the profile's [0]: nothing to run" in caplog.text
    with pytest.raises(PlanError, match="a sweep's seeds must be 'all' or a list of seeds, got 'first'"):
        units({"converge": {"seeds": "first"}}, [0], lambda sweep: set())


def test_status_says_what_is_done_what_runs_next_and_what_waits():
    sweeps = {"converge": {"seeds": "all"}, "main": {"of": "converge", "seeds": "all"}, "blank": {"eval": [], "of": "main"}}
    names = {"converge": ["seed={seed}"], "main": ["head=ret_c,seed={seed}", "head=ret_s,seed={seed}"], "blank": ["b"]}
    finished = {"converge/seed=0", "main/head=ret_c,seed=0"}
    lines = status(sweeps, [0, 1], jobs_of(names), is_done=lambda j: f"{j.into}/{j.name}" in finished)
    assert lines == ["converge, seed 0: 1/1 done", "converge, seed 1: 0/1 done; to run: seed=1",
                     "main, seed 0: 1/2 done; to run: head=ret_s,seed=0", "main, seed 1: waits for converge seed 1",
                     "blank, seed 0: waits for main seed 0", "blank, seed 1: waits for main seed 1"]  # fmt: skip
    # an interrupted job says how far it got (runner.progress: from its CSV log)
    lines = status(sweeps, [0, 1], jobs_of(names), is_done=lambda j: f"{j.into}/{j.name}" in finished,
                   progress=lambda j: "resumes after epoch 3, val/minADE 1.234" if j.name == "seed=1" else "")  # fmt: skip
    assert "converge, seed 1: 0/1 done; to run: seed=1 [resumes after epoch 3, val/minADE 1.234]" in lines


def test_units_on_record_are_skipped_unless_a_unit_that_depends_on_them_still_runs():
    # a new machine: the run directories are gone, the published record stays
    sweeps = {"physics": {}, "converge": {}, "main": {"of": "converge"}, "blank": {"eval": [], "of": "main"},
              "budget": {"of": "converge"}}  # fmt: skip
    names = {"physics": ["cv"], "converge": ["seed=0"], "main": ["head=ret_c < converge/seed=0", "head=ret_s < converge/seed=0"],
             "blank": ["head=ret_c < main/head=ret_c"],
             "budget": ["epochs=001 < converge/seed=0", "epochs=002 < converge/seed=0"]}  # fmt: skip
    plan = jobs_of(names, {"blank": "eval"})

    last = Recorder(0.01)

    def run(record: set[str]) -> list[str]:
        nonlocal last
        last = rec = Recorder(0.01)
        run_sweeps(sweeps, [0], plan, rec.run, rec.publish, cores=2, plan_record=plan,
                   on_record=lambda j: f"{j.into}/{j.name}" in record)  # fmt: skip
        return sorted(rec.spans)

    everything = {j.key for sweep in names for j in plan(sweep, 0)}
    assert run(everything) == []
    # blank is not on record: the main run it reads runs again for its checkpoint, and so does converge for that
    # run's predictor; main's other head is not rerun (nothing reads it), nor is budget's first rung, nor physics
    missing = {"blank/head=ret_c", "budget/epochs=002"}
    assert run(everything - missing) == ["blank/head=ret_c", "budget/epochs=002", "converge/seed=0", "main/head=ret_c"]
    # those run again for their checkpoints keep their record (the publisher only compares)
    assert sorted(last.published) == ["blank/head=ret_c", "budget/epochs=002", "converge/seed=0 (again)",
                                      "main/head=ret_c (again)"]  # fmt: skip
    lines = status(sweeps, [0], plan, is_done=lambda j: False, plan_record=plan,
                   on_record=lambda j: j.key in everything - missing)  # fmt: skip
    assert lines == ["physics, seed 0: on record",
                     "converge, seed 0: 0/1 done; to run: seed=0 (on record; again, for the runs that read it)",
                     "main, seed 0: waits for converge seed 0", "blank, seed 0: waits for main seed 0",
                     "budget, seed 0: waits for converge seed 0"]  # fmt: skip
    # the baseline is not on record (trained anew): every run that reads it is stale, made anew, and replaces its record
    assert run(everything - {"converge/seed=0"}) == sorted(everything - {"physics/cv"})
    assert not any(p.endswith("(again)") for p in last.published)


def test_the_first_job_goes_to_the_lowest_seed_and_earliest_sweep_not_to_the_first_planned():
    # converge plans slowly (it reads its record); physics_retro, later in the profile, is planned at once
    sweeps = {"converge": {"seeds": "all"}, "main": {"of": "converge", "seeds": "all"}, "physics_retro": {}}
    rec = Recorder(0.02)

    def plan(sweep: str, seed: int) -> list[Job]:
        if sweep == "converge":
            time.sleep(0.1)
        return [Job("train", sweep, f"seed={seed}")]

    run_sweeps(sweeps, [0, 1], plan, rec.run, rec.publish, cores=1)
    starts = sorted(rec.spans, key=lambda k: rec.spans[k][0])
    assert starts == ["converge/seed=0", "main/seed=0", "physics_retro/seed=0", "converge/seed=1", "main/seed=1"]


def test_an_evaluation_on_record_runs_for_the_new_runs_of_a_sweep_that_still_runs():
    # memory seed 1: its Ret-C runs and their blank evaluations are on record, the baseline is not: once the baseline
    # has trained, blank must evaluate it too, so neither is settled (and blank needs every memory checkpoint)
    sweeps = {"memory": {"seeds": "all"}, "blank_memory": {"eval": [], "of": "memory"}}
    record = {"memory/ret_c,seed=1", "blank_memory/ret_c,seed=1"}
    # planned from the record: a training sweep names its whole grid, an evaluation the source runs on record
    names = {"memory": ["ret_c,seed={seed}", "none,seed={seed}"],
             "blank_memory": ["ret_c,seed={seed} < memory/ret_c,seed={seed}"]}
    graph = units(sweeps, [1], lambda sweep: set())
    settlement = settled(graph, jobs_of(names, {"blank_memory": "eval"}), lambda j: j.key in record)
    # only the new baseline trains; the Ret-C run is not needed again (blank's evaluation of it is on record)
    assert settlement.done == set() and settlement.fresh == {"memory/none,seed=1"} and settlement.again == set()


def test_a_run_warm_started_from_a_baseline_made_anew_is_stale_and_its_evaluation_too():
    # memory_warm on record started from converge's ladder; converge is trained anew: the record cannot name its
    # ladder, so memory_warm is planned from runs not on record, and made anew with its evaluation
    sweeps = {"converge": {}, "memory_warm": {"of": "converge"}, "blank_memory_warm": {"eval": [], "of": "memory_warm"}}
    record = {"memory_warm/ret_c,seed=0", "blank_memory_warm/ret_c,seed=0"}

    def plan_record(sweep: str, seed: int) -> list[Job]:
        if sweep == "memory_warm":
            raise SweepFailed("converge/seed=0 has no checkpoint after 9 epochs on record")
        return jobs_of({"converge": ["seed=0"], "blank_memory_warm": ["ret_c,seed=0 < memory_warm/ret_c,seed=0"]},
                       {"blank_memory_warm": "eval"})(sweep, seed)  # fmt: skip

    graph = units(sweeps, [0], lambda sweep: set())
    settlement = settled(graph, plan_record, lambda j: j.key in record)
    assert settlement.remade == {("memory_warm", 0), ("blank_memory_warm", 0)} and settlement.done == set()
    warm = Job("train", "memory_warm", "ret_c,seed=0", source="converge/seed=0")
    assert settlement.to_run(("memory_warm", 0), [warm], lambda j: j.key in record, run_again=lambda j, epochs: None) == [warm]


def test_a_baseline_made_again_for_early_rungs_trains_only_as_far_as_they_read():
    # a new machine: the budget's rungs 2 and 4 are still to run, everything else is on record
    sweeps = {"converge": {}, "main": {"of": "converge"}, "budget": {"of": "converge"}}
    names = {"converge": ["seed=0"], "main": ["head=ret_c < converge/seed=0"],
             "budget": [f"epochs={e:03d} < converge/seed=0@{e}" for e in (1, 2, 4)]}  # fmt: skip
    plan, graph = jobs_of(names), units(sweeps, [0], lambda sweep: set())
    everything = {j.key for sweep in names for j in plan(sweep, 0)}
    record = everything - {"budget/epochs=002", "budget/epochs=004"}
    settlement = settled(graph, plan, lambda j: j.key in record)
    assert settlement.again == {"converge/seed=0"} and settlement.needs == {"converge/seed=0": 4}
    asked = []
    settlement.to_run(("converge", 0), plan("converge", 0), lambda j: j.key in record,
                      run_again=lambda job, epochs: asked.append((job.key, epochs)))  # fmt: skip
    assert asked == [("converge/seed=0", 4)]
    lines = status(sweeps, [0], plan, is_done=lambda j: False, plan_record=plan, on_record=lambda j: j.key in record)
    again = "(on record; again, for the runs that read it: up to epoch 4 at most)"
    assert f"converge, seed 0: 0/1 done; to run: seed=0 {again}" in lines
    # made partly before, 8 epochs of it (Job.finished): far enough for these readers, so the budget goes on at once
    def partly(job: Job, epochs: int | None) -> Job:
        return replace(job, again=True, partial=epochs or 0)

    lines = status(sweeps, [0], plan, is_done=lambda j: 0 < j.partial <= 8, plan_record=plan,
                   on_record=lambda j: j.key in record, run_again=partly)  # fmt: skip
    assert "converge, seed 0: 1/1 done" in lines and any(line.startswith("budget, seed 0: 1/3 done") for line in lines)
    # a reader of its best checkpoint (main) needs the whole run
    settlement = settled(graph, plan, lambda j: j.key in everything - {"budget/epochs=002", "main/head=ret_c"})
    assert settlement.needs == {"converge/seed=0": None}


def test_a_unit_on_record_whose_source_is_made_again_with_other_numbers_is_made_anew_in_the_same_run():
    # a new machine: budget's rung 2 is to run, so converge is made again for its checkpoints, and it ends with other
    # numbers (another kind of CPU): its record is replaced and every record that read the old one turns stale while
    # the plan runs, main and blank too, which were settled as on record at the start
    sweeps = {"converge": {}, "main": {"of": "converge"}, "blank": {"eval": [], "of": "main"}, "budget": {"of": "converge"}}
    names = {"converge": ["seed=0"], "main": ["head=ret_c < converge/seed=0", "head=ret_s < converge/seed=0"],
             "blank": ["head=ret_c < main/head=ret_c"],
             "budget": ["epochs=001 < converge/seed=0", "epochs=002 < converge/seed=0"]}  # fmt: skip
    plan = jobs_of(names, {"blank": "eval"})
    jobs = [j for sweep in names for j in plan(sweep, 0)]
    record, lock = {j.key for j in jobs} - {"budget/epochs=002"}, threading.Lock()
    rec = Recorder(0.01)

    def publish(job: Job, run_dir: Path) -> None:  # replaces the record; its readers' records no longer match it
        rec.publish(job, run_dir)
        with lock:
            record.add(job.key)
            record.difference_update(j.key for j in jobs if j.source == job.key)

    run_sweeps(sweeps, [0], plan, rec.run, publish, cores=2, plan_record=plan, on_record=lambda j: j.key in record)
    assert sorted(rec.spans) == sorted(j.key for j in jobs)  # every reader of the new baseline, down to blank
    assert record == {j.key for j in jobs}
    # with the same numbers (its record kept) nothing that was on record runs
    rec, record = Recorder(0.01), {j.key for j in jobs} - {"budget/epochs=002"}
    run_sweeps(sweeps, [0], plan, rec.run, rec.publish, cores=2, plan_record=plan, on_record=lambda j: j.key in record)
    assert sorted(rec.spans) == ["budget/epochs=002", "converge/seed=0"]
