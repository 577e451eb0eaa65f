# Nightly sensitivity study: run sweeps/sensitivity.toml, report the Sobol'
# indices of every figure, and compare the tables run by run with the last
# successful night's. The job fails when a figure moved by more than 1 %
# (drivesweep report exits 1) or the input is bad (exit 2). The report goes
# to the job summary and, with its figures, into an artefact.
#
# After an intended change of the model's behaviour, run the workflow by
# hand with "accept" ticked: it reports the changes without failing, and its
# tables become the next night's baseline.
name: nightly sensitivity

on:
  schedule:
    - cron: "23 2 * * *"
  workflow_dispatch:
    inputs:
      accept:
        description: "Accept changed figures (tonight's tables become the baseline)"
        type: boolean
        default: false

permissions:
  contents: read
  actions: read

concurrency:
  group: nightly-sensitivity
  cancel-in-progress: false

env:
  CARGO_TERM_COLOR: never
  MAX_CHANGE_PCT: "1"

jobs:
  sensitivity:
    runs-on: ubuntu-latest
    timeout-minutes: 120
    steps:
      - uses: actions/checkout@v4

      - name: Rust toolchain
        run: rustup toolchain install stable --profile minimal && rustup default stable

      - name: Cache cargo and the release build
        uses: actions/cache@v4
        with:
          path: |
            ~/.cargo/registry/index
            ~/.cargo/registry/cache
            ~/.cargo/git/db
            target
          key: nightly-release-${{ runner.os }}-${{ hashFiles('Cargo.lock') }}
          restore-keys: nightly-release-${{ runner.os }}-

      - name: Build
        run: cargo build --release --locked

      - name: Run the sweep
        run: ./target/release/drivesweep run sweeps/sensitivity.toml --out results/sensitivity --quiet

      - name: Find the last successful night
        id: previous
        env:
          GH_TOKEN: ${{ github.token }}
        run: |
          run_id=$(gh run list --repo "$GITHUB_REPOSITORY" --workflow nightly.yml \
            --branch "$GITHUB_REF_NAME" --status success --limit 1 \
            --json databaseId --jq '.[0].databaseId // empty')
          echo "run_id=$run_id" >> "$GITHUB_OUTPUT"
          echo "baseline run: ${run_id:-none}"

      - name: Download its tables
        if: steps.previous.outputs.run_id != ''
        # A night whose artefact has expired leaves no baseline: report
        # without one rather than fail.
        continue-on-error: true
        uses: actions/download-artifact@v4
        with:
          name: sensitivity-results
          path: prev
          run-id: ${{ steps.previous.outputs.run_id }}
          github-token: ${{ github.token }}

      - name: Report
        id: report
        run: |
          baseline=()
          if [ -f prev/manifest.json ]; then
            baseline=(--baseline prev)
          else
            echo "no baseline: reporting without a comparison"
          fi
          set +e
          ./target/release/drivesweep report results/sensitivity "${baseline[@]}" \
            --out report --max-change "$MAX_CHANGE_PCT" > /dev/null
          status=$?
          set -e
          echo "status=$status" >> "$GITHUB_OUTPUT"
          if [ -f report/report.md ]; then
            cat report/report.md >> "$GITHUB_STEP_SUMMARY"
          fi

      # Uploaded before the verdict, so a red night still shows its tables
      # and report.
      - name: Upload the tables
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: sensitivity-results
          path: results/sensitivity
          retention-days: 30

      - name: Upload the report
        if: always()
        uses: actions/upload-artifact@v4
        with:
          name: sensitivity-report
          path: report
          retention-days: 30

      - name: Verdict
        env:
          STATUS: ${{ steps.report.outputs.status }}
          ACCEPT: ${{ inputs.accept }}
        run: |
          case "$STATUS" in
            0) echo "no figure moved by more than ${MAX_CHANGE_PCT} %" ;;
            1) if [ "$ACCEPT" = "true" ]; then
                 echo "::warning::figures changed; accepted by hand, tonight's tables are the new baseline"
               else
                 echo "::error::figures changed by more than ${MAX_CHANGE_PCT} % against last night (see the job summary)"
                 exit 1
               fi ;;
            *) echo "::error::drivesweep report failed (exit status ${STATUS:-unknown}): bad input"
               exit 1 ;;
          esac
