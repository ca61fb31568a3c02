# Unit tests of the readings alerts (promtool test rules); stale limit 30m, minute steps.
#   pump-1: a reading every minute                          -> nothing
#   pump-2: readings stop at minute 20 (gauge stays 1200 s) -> LubmonAssetReadingsStopped from minute 50
#   pump-3: readings stop at minute 20 and a restart clears
#           its series                                      -> LubmonAssetReadingsStopped all the same
#   pump-6: registered (status series at 0), never a reading -> LubmonAssetNeverReported after 30m
# Second test, a restart: pump-7's readings stop at minute 20; at minute 80 its replica restarts (no
# series for 2 minutes) and exports the gauge again from the database -> firing from minute 50, through
# the restart, and still at 26 h.
rule_files:
  - ../rules/lubmon.yml
evaluation_interval: 1m
tests:
  - interval: 1m
    input_series:
      - series: 'lubmon_asset_last_reading_timestamp_seconds{job="lubmon",instance="lubmon-1:8000",asset_id="pump-1",kind="vibration"}'
        values: '0+60x90'
      - series: 'lubmon_asset_status{job="lubmon",instance="lubmon-1:8000",asset_id="pump-1",status="ok"}'
        values: '1x90'
      - series: 'lubmon_asset_last_reading_timestamp_seconds{job="lubmon",instance="lubmon-1:8000",asset_id="pump-2",kind="vibration"}'
        values: '0+60x20 1200x70'
      - series: 'lubmon_asset_status{job="lubmon",instance="lubmon-1:8000",asset_id="pump-2",status="ok"}'
        values: '1x90'
      - series: 'lubmon_asset_last_reading_timestamp_seconds{job="lubmon",instance="lubmon-2:8000",asset_id="pump-3",kind="film"}'
        values: '0+60x20 _x70'
      - series: 'lubmon_asset_status{job="lubmon",instance="lubmon-2:8000",asset_id="pump-3",status="ok"}'
        values: '1x20 _x70'
      - series: 'lubmon_asset_status{job="lubmon",instance="lubmon-1:8000",asset_id="pump-6",status="ok"}'
        values: '0x90'
      - series: 'lubmon_asset_status{job="lubmon",instance="lubmon-1:8000",asset_id="pump-6",status="warming_up"}'
        values: '0x90'
    alert_rule_test:
      # At 45m the newest readings of pump-2 and pump-3 are 25 minutes old: below the limit.
      - eval_time: 45m
        alertname: LubmonAssetReadingsStopped
        exp_alerts: []
      - eval_time: 55m
        alertname: LubmonAssetReadingsStopped
        exp_alerts:
          - exp_labels: {severity: warning, asset_id: pump-2}
            exp_annotations:
              summary: "Asset pump-2 sends no readings"
              description: "The newest reading of asset pump-2 was measured 35m 0s ago (limit 30m). Check its sensors and gateway."
          - exp_labels: {severity: warning, asset_id: pump-3}
            exp_annotations:
              summary: "Asset pump-3 sends no readings"
              description: "The newest reading of asset pump-3 was measured 35m 0s ago (limit 30m). Check its sensors and gateway."
      - eval_time: 25m
        alertname: LubmonAssetNeverReported
        exp_alerts: []
      - eval_time: 35m
        alertname: LubmonAssetNeverReported
        exp_alerts:
          - exp_labels: {severity: warning, asset_id: pump-6}
            exp_annotations:
              summary: "Asset pump-6 has sent no reading yet"
              description: "Asset pump-6 is registered but lubmon has received no reading for it in 30m."
  - interval: 1m
    input_series:
      - series: 'lubmon_asset_last_reading_timestamp_seconds{job="lubmon",instance="lubmon-1:8000",asset_id="pump-7",kind="vibration"}'
        values: '0+60x20 1200x60 _x2 1200x1500'
      - series: 'lubmon_asset_status{job="lubmon",instance="lubmon-1:8000",asset_id="pump-7",status="ok"}'
        values: '1x80 _x2 1x1500'
    alert_rule_test:
      - eval_time: 45m
        alertname: LubmonAssetReadingsStopped
        exp_alerts: []
      - eval_time: 70m
        alertname: LubmonAssetReadingsStopped
        exp_alerts:
          - exp_labels: {severity: warning, asset_id: pump-7}
            exp_annotations:
              summary: "Asset pump-7 sends no readings"
              description: "The newest reading of asset pump-7 was measured 50m 0s ago (limit 30m). Check its sensors and gateway."
      # During the restart: no series, the look-back still has the newest reading.
      - eval_time: 82m
        alertname: LubmonAssetReadingsStopped
        exp_alerts:
          - exp_labels: {severity: warning, asset_id: pump-7}
            exp_annotations:
              summary: "Asset pump-7 sends no readings"
              description: "The newest reading of asset pump-7 was measured 1h 2m 0s ago (limit 30m). Check its sensors and gateway."
      # Beyond the look-back of a day: the re-exported gauge keeps it firing.
      - eval_time: 26h
        alertname: LubmonAssetReadingsStopped
        exp_alerts:
          - exp_labels: {severity: warning, asset_id: pump-7}
            exp_annotations:
              summary: "Asset pump-7 sends no readings"
              description: "The newest reading of asset pump-7 was measured 1d 1h 40m 0s ago (limit 30m). Check its sensors and gateway."
      - eval_time: 26h
        alertname: LubmonAssetNeverReported
        exp_alerts: []
