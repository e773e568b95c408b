"""Store contract: runs record what they need (requires) and what made them (environment);
a claim with ``plugins`` hands a worker only jobs of runs it can run."""

from __future__ import annotations

V = [0.1, 0.2, 0.3]
SINE = ["controller:example-sine", "objective:distance"]
CPG = ["controller:cpg", "objective:distance"]
BUILTINS = ["controller:cpg", "controller:fourier", "controller:lsm", "objective:distance"]


def test_requires_and_environment_are_stored(store, make_run):
    env = {"modgait": "0.1.0", "pybullet": "3.2.6", "plugins": {"controller": {"name": "cpg", "package": "modgait", "version": "0.1.0"}}}
    run = make_run(requires=list(reversed(SINE)), environment=env)
    again = store.get_run(run["id"])
    assert again["requires"] == sorted(SINE) and again["environment"] == env
    plain = make_run()
    assert store.get_run(plain["id"])["requires"] == [] and store.get_run(plain["id"])["environment"] is None


def test_a_worker_without_a_runs_plugin_never_claims_its_jobs(store, make_run):
    sine, cpg, bench = make_run(trials=1, requires=SINE), make_run(trials=1, requires=CPG), make_run(trials=1)
    for run in (sine, cpg, bench):
        store.add_evaluations(run["id"], generation=0, params=[V, V])
    # the sine run's jobs are the oldest, yet a worker without the plugin skips them
    assert store.has_claimable(plugins=BUILTINS)
    jobs = store.claim("w-plain", max_jobs=10, plugins=BUILTINS)
    assert sorted({j["run_id"] for j in jobs}) == sorted([cpg["id"], bench["id"]]) and len(jobs) == 4
    assert store.claim("w-plain", max_jobs=10, plugins=BUILTINS) == []
    assert not store.has_claimable(plugins=BUILTINS)
    assert store.claim("w-plain", max_jobs=10, run_id=sine["id"], plugins=BUILTINS) == []
    # a worker with it takes them; one that says nothing (older workers) takes anything
    assert store.has_claimable(plugins=[*BUILTINS, "controller:example-sine"])
    lab = store.claim("w-lab", max_jobs=1, plugins=[*BUILTINS, "controller:example-sine"])
    assert [j["run_id"] for j in lab] == [sine["id"]]
    anyone = store.claim("w-old", max_jobs=10)
    assert [j["run_id"] for j in anyone] == [sine["id"]]


def test_an_empty_plugin_list_runs_only_runs_that_need_nothing(store, make_run):
    cpg, bench = make_run(trials=1, requires=CPG), make_run(trials=1)
    store.add_evaluations(cpg["id"], generation=0, params=[V])
    store.add_evaluations(bench["id"], generation=0, params=[V])
    assert [j["run_id"] for j in store.claim("w-bare", max_jobs=5, plugins=[])] == [bench["id"]]


def test_workers_record_what_they_advertised(store, make_run):
    store.claim("w-lab", plugins=["controller:example-sine", "objective:distance"])
    store.claim("w-old")
    workers = {w["worker_id"]: w for w in store.list_workers()}
    assert workers["w-lab"]["plugins"] == ["controller:example-sine", "objective:distance"]
    assert workers["w-old"]["plugins"] is None
    store.claim("w-lab")  # a claim that says nothing keeps what it said before
    assert {w["worker_id"]: w for w in store.list_workers()}["w-lab"]["plugins"] == ["controller:example-sine", "objective:distance"]
