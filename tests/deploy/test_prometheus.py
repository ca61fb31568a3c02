"""Prometheus side of the stack: promtool check config / check rules / test rules, and the hold times.

The shipped rules file is ``lubmon alerts render`` with the defaults; the unit tests in
deploy/prometheus/tests/ show each alert firing when it should and not when it should not (a single
noisy window, a short burst of errors). Rendering with another hold time changes what fires, which the
tests here show by running the same unit tests against it.
"""

from __future__ import annotations

import shutil
import subprocess
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest
import yaml

from service.cli.alerts import render_rules

REPO = Path(__file__).resolve().parents[2]
PROMETHEUS = REPO / "deploy" / "prometheus"
UNIT_TESTS = sorted((PROMETHEUS / "tests").glob("*.yml"))
BUILTIN_SERIES = {"up", "ALERTS"}  # written by Prometheus itself, not by lubmon


def promtool(*args: str, cwd: Path | None = None) -> subprocess.CompletedProcess[str]:
    executable = shutil.which("promtool")
    if executable is None:
        pytest.fail("promtool is not installed; run scripts/install-system-deps.sh (make test does)")
    return subprocess.run(
        [executable, *args], cwd=cwd, capture_output=True, text=True, timeout=120, check=False
    )


def test_the_shipped_rules_are_the_default_rendering() -> None:
    assert (PROMETHEUS / "rules" / "lubmon.yml").read_text() == render_rules()


def test_promtool_check_rules() -> None:
    result = promtool("check", "rules", str(PROMETHEUS / "rules" / "lubmon.yml"))
    assert result.returncode == 0, result.stdout + result.stderr
    assert "SUCCESS: 19 rules found" in result.stdout


@pytest.mark.parametrize("unit_test", UNIT_TESTS, ids=lambda path: path.name)
def test_promtool_test_rules(unit_test: Path) -> None:
    result = promtool("test", "rules", unit_test.name, cwd=unit_test.parent)
    assert result.returncode == 0, result.stdout + result.stderr
    assert "SUCCESS" in result.stdout


def test_every_alert_has_a_unit_test_that_fires_and_one_that_does_not(rules: dict[str, Any]) -> None:
    alerts = {rule["alert"] for group in rules["groups"] for rule in group["rules"] if "alert" in rule}
    fires: set[str] = set()
    silent: set[str] = set()
    for path in UNIT_TESTS:
        unit = yaml.safe_load(path.read_text())
        for case in unit["tests"]:
            for check in case.get("alert_rule_test", []):
                (fires if check["exp_alerts"] else silent).add(check["alertname"])
    assert fires == alerts
    assert silent == alerts


def test_every_recording_rule_is_unit_tested_or_used(
    rules: dict[str, Any], dashboard: dict[str, Any], promql: ModuleType
) -> None:
    tested = set()
    for path in UNIT_TESTS:
        unit = yaml.safe_load(path.read_text())
        for case in unit["tests"]:
            tested.update(check["expr"] for check in case.get("promql_expr_test", []))
    used = set().union(*(promql.metric_names(expr) for expr in promql.rule_queries(rules)))
    used |= set().union(*(promql.metric_names(expr) for expr in promql.dashboard_queries(dashboard)))
    for name in promql.recorded_names(rules):
        assert name in tested or name in used, name


def test_promtool_check_config(tmp_path: Path, prometheus_config: dict[str, Any]) -> None:
    """The shipped configuration, with the one path that exists only in the container made local.

    promtool checks that the credentials file exists; inside the stack it is the compose secret
    /run/secrets/lubmon_metrics_key (tests/deploy/test_compose.py checks that mapping).
    """
    text = (PROMETHEUS / "prometheus.yml").read_text()
    secret = "/run/secrets/lubmon_metrics_key"
    assert text.count(secret) == 1
    key = tmp_path / "lubmon_metrics_key"
    key.write_text((REPO / "deploy" / "secrets" / "lubmon_metrics_key").read_text())
    (tmp_path / "prometheus.yml").write_text(text.replace(secret, str(key)))
    shutil.copytree(PROMETHEUS / "rules", tmp_path / "rules")
    result = promtool("check", "config", str(tmp_path / "prometheus.yml"))
    assert result.returncode == 0, result.stdout + result.stderr
    # The rule files were found through the relative glob and checked too.
    assert "SUCCESS: 19 rules found" in result.stdout
    assert prometheus_config["rule_files"] == ["rules/*.yml"]


def test_promtool_rejects_a_broken_config(tmp_path: Path) -> None:
    """The check above can fail: a scrape job without a name is refused."""
    (tmp_path / "prometheus.yml").write_text("scrape_configs:\n  - static_configs: [{targets: [a:1]}]\n")
    result = promtool("check", "config", str(tmp_path / "prometheus.yml"))
    assert result.returncode != 0


def test_every_dashboard_query_parses(tmp_path: Path, dashboard: dict[str, Any], promql: ModuleType) -> None:
    """promtool parses each dashboard query (Grafana's variables substituted) as a recording rule."""
    queries = [
        promql.substitute_grafana_variables(query, {"$asset": ".*"})
        for query in promql.dashboard_queries(dashboard)
    ]
    assert len(queries) >= 20
    rules = {
        "groups": [
            {
                "name": "dashboard",
                "rules": [{"record": f"dashboard:query{i}", "expr": q} for i, q in enumerate(queries)],
            }
        ]
    }
    path = tmp_path / "dashboard-queries.yml"
    path.write_text(yaml.safe_dump(rules))
    result = promtool("check", "rules", str(path))
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_dashboard_shows_what_the_issue_asks_for(dashboard: dict[str, Any], promql: ModuleType) -> None:
    """Stage per asset, stage probabilities over time, the four indicators, ingest rates, errors, latency."""
    by_title = {panel["title"]: [t["expr"] for t in panel["targets"]] for panel in dashboard["panels"]}
    names = {
        title: set().union(*(promql.metric_names(e) for e in exprs)) for title, exprs in by_title.items()
    }
    assert names["Current stage"] == names["Stage over time"] == {"asset:lubmon_asset_stage:index"}
    assert names["Stage probabilities"] == {"asset_stage:lubmon_asset_stage_probability:latest"}
    indicators = {
        "asset:lubmon_asset_oil_film_thickness_meters:latest",
        "asset:lubmon_asset_wear_surface_roughness_meters:latest",
        "asset:lubmon_asset_contact_resonance_frequency_hertz:latest",
        "asset:lubmon_asset_contact_resonance_amplitude:latest",
    }
    assert indicators <= set().union(*names.values())
    assert "lubmon_readings_ingested_total" in names["Readings stored"]
    assert "lubmon_readings_rejected_total" in names["Readings rejected"]
    latency = by_title["Reading processing time"] + by_title["HTTP request latency (p95) by route"]
    assert sum("histogram_quantile" in expr for expr in latency) == 4
    assert all(dashboard["panels"][i]["id"] == i + 1 for i in range(len(dashboard["panels"])))


def run_unit_test_against(
    rules_text: str, unit_test: Path, tmp_path: Path
) -> subprocess.CompletedProcess[str]:
    """promtool test rules on ``unit_test`` with ``rules_text`` in place of the shipped rules."""
    (tmp_path / "rules").mkdir(exist_ok=True)
    (tmp_path / "tests").mkdir(exist_ok=True)
    (tmp_path / "rules" / "lubmon.yml").write_text(rules_text)
    shutil.copy(unit_test, tmp_path / "tests" / unit_test.name)
    return promtool("test", "rules", unit_test.name, cwd=tmp_path / "tests")


def test_a_hold_shorter_than_the_noisy_window_pages_for_it(tmp_path: Path) -> None:
    """With --hold 2m, pump-2's 5-minute noisy window in stages.yml fires LubmonAssetSevereWear.

    2m, not 4m: Prometheus (and promtool) may evaluate the alert group before or after the recording
    group at the same instant, so an alert can see a recorded series one evaluation (1m) late.
    """
    result = run_unit_test_against(render_rules(hold="2m"), PROMETHEUS / "tests" / "stages.yml", tmp_path)
    assert result.returncode != 0
    output = result.stdout + result.stderr
    assert 'asset_id="pump-2"' in output
    assert "LubmonAssetSevereWear" in output


def hold_test() -> dict[str, Any]:
    """A unit test for rules rendered with --hold 3m --job plant-a: an asset in severe wear from the start."""
    labels = 'job="plant-a",instance="x:8000",asset_id="a1"'
    probabilities = {"good_lubrication": "0.1x20", "normal_wear": "0.25x20", "severe_wear": "0.65x20"}
    series = [
        {
            "series": f'lubmon_asset_last_reading_timestamp_seconds{{{labels},kind="vibration"}}',
            "values": "0+60x20",
        },
        {"series": f'lubmon_asset_status{{{labels},status="ok"}}', "values": "1x20"},
    ] + [
        {"series": f'lubmon_asset_stage_probability{{{labels},stage="{stage}"}}', "values": values}
        for stage, values in probabilities.items()
    ]
    firing = {
        "exp_labels": {"severity": "critical", "asset_id": "a1", "stage": "severe_wear"},
        "exp_annotations": {
            "summary": "Asset a1 is in severe wear",
            "description": "lubmon has assessed asset a1 as severe wear for at least 3m "
            "(probability now 65%). Act now: relubricate or stop.",
        },
    }
    checks = [
        {"eval_time": "2m", "alertname": "LubmonAssetSevereWear", "exp_alerts": []},
        {"eval_time": "4m", "alertname": "LubmonAssetSevereWear", "exp_alerts": [firing]},
    ]
    return {
        "rule_files": ["../rules/lubmon.yml"],
        "evaluation_interval": "1m",
        "tests": [{"interval": "1m", "input_series": series, "alert_rule_test": checks}],
    }


def test_a_rendered_hold_and_job_take_effect(tmp_path: Path) -> None:
    """--hold 3m --job plant-a: severe wear from the start fires at 3m, not at 2m, on that job's series."""
    unit = tmp_path / "hold.yml"
    unit.write_text(yaml.safe_dump(hold_test(), width=1000))
    result = run_unit_test_against(render_rules(hold="3m", job="plant-a"), unit, tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr
    # The default job name does not select these series: the same test fails.
    result = run_unit_test_against(render_rules(hold="3m"), unit, tmp_path)
    assert result.returncode != 0


def stale_after_test() -> dict[str, Any]:
    """A unit test for rules rendered with --stale-after 2d, 5-minute steps for 50 hours.

    Both assets' readings stop at minute 10. a1's replica restarts at minute 60 (no series for 10
    minutes) and exports the gauge again from the database; a2's replica goes away at minute 60 for good.
    """
    steps = 50 * 12

    def series(asset_id: str, values: str) -> dict[str, str]:
        labels = f'job="lubmon",instance="{asset_id}:8000",asset_id="{asset_id}",kind="vibration"'
        return {"series": f"lubmon_asset_last_reading_timestamp_seconds{{{labels}}}", "values": values}

    def firing(asset_id: str, ago: str) -> dict[str, Any]:
        return {
            "exp_labels": {"severity": "warning", "asset_id": asset_id},
            "exp_annotations": {
                "summary": f"Asset {asset_id} sends no readings",
                "description": f"The newest reading of asset {asset_id} was measured {ago} ago (limit 2d). "
                "Check its sensors and gateway.",
            },
        }

    checks = [
        {"eval_time": "47h", "alertname": "LubmonAssetReadingsStopped", "exp_alerts": []},
        {
            "eval_time": "48h15m",
            "alertname": "LubmonAssetReadingsStopped",
            "exp_alerts": [firing("a1", "2d 0h 5m 0s"), firing("a2", "2d 0h 5m 0s")],
        },
        {
            "eval_time": "50h",
            "alertname": "LubmonAssetReadingsStopped",
            "exp_alerts": [firing("a1", "2d 1h 50m 0s"), firing("a2", "2d 1h 50m 0s")],
        },
    ]
    return {
        "rule_files": ["../rules/lubmon.yml"],
        "evaluation_interval": "5m",
        "tests": [
            {
                "interval": "5m",
                "input_series": [
                    series("a1", f"0+300x2 600x10 _x2 600x{steps - 14}"),
                    series("a2", "0+300x2 600x10"),
                ],
                "alert_rule_test": checks,
            }
        ],
    }


def test_a_rendered_readings_limit_beyond_a_day_fires(tmp_path: Path) -> None:
    """--stale-after 2d fires after 2 days, for a restarted replica and for one that went away."""
    unit = tmp_path / "stale.yml"
    unit.write_text(yaml.safe_dump(stale_after_test(), width=1000))
    result = run_unit_test_against(render_rules(stale_after="2d"), unit, tmp_path)
    assert result.returncode == 0, result.stdout + result.stderr


def test_the_rules_select_only_lubmon_series_and_prometheus_builtins(
    rules: dict[str, Any], promql: ModuleType
) -> None:
    recorded = promql.recorded_names(rules)
    for expr in promql.rule_queries(rules):
        for name in promql.metric_names(expr) - recorded:
            assert name.startswith("lubmon_") or name in BUILTIN_SERIES, name
