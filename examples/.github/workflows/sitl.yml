# Mission tests in a user's own repository: install ehgo-sitl from git (its pytest
# plugin comes with it), then plain pytest. Copy this file to .github/workflows/ and the
# examples/test_*.py beside your tests.
name: sitl mission tests
on: [push, pull_request]
jobs:
  sitl:
    runs-on: ubuntu-latest
    timeout-minutes: 30
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      # editable from a clone: the stack's processes read the package's configs/
      - name: install ehgo-sitl (with mavsdk for the MAVSDK example)
        run: |
          git clone --depth 1 https://github.com/OWNER/ehgo-sitl.git "$RUNNER_TEMP/ehgo-sitl"
          python -m pip install -e "$RUNNER_TEMP/ehgo-sitl[test]"
      - name: mission tests
        run: python -m pytest -v --sitl-speed max --sitl-runs sitl-runs
      - name: keep the run folders of failed tests
        if: failure()
        uses: actions/upload-artifact@v4
        with:
          name: sitl-runs
          path: sitl-runs/
