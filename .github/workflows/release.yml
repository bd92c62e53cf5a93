# The release: on a tag vX.Y.Z (the version of heading_gui/_version.py), the Linux archive and the
# Windows installer, each built, smoke-tested (installer/smoke_test.py: --version, the lazily
# imported modules, the demo's protocol with as many pages as the source tree writes, the window on
# the demo) and uploaded as artifacts. Run by hand (workflow_dispatch) it builds and tests only.
name: Release

on:
  push:
    tags: ["v*"]
  workflow_dispatch:

permissions:
  contents: read

env:
  QT_QPA_PLATFORM: offscreen
  UV_PYTHON: "3.11"

jobs:
  linux:
    # The oldest runner: the bundle needs the glibc of the build machine (PySide6 needs 2.34).
    runs-on: ubuntu-22.04
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - name: System libraries (the Qt X11 plugin's are bundled only when present)
        run: |
          sudo apt-get update -qq
          sudo apt-get install -y -qq --no-install-recommends libegl1 libgl1 libxkbcommon0 \
            libfontconfig1 libfreetype6 libx11-6 libx11-xcb1 libxcb-icccm4 libxcb-keysyms1 \
            libxcb-cursor0 libxcb-image0 libxcb-render-util0 libxkbcommon-x11-0 binutils fonts-dejavu-core
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: astral-sh/setup-uv@v6
      - run: uv sync --locked
      - name: The tag is the version
        if: startsWith(github.ref, 'refs/tags/')
        env:
          TAG: ${{ github.ref_name }}
        run: |
          version=$(uv run python -c 'from heading_gui import __version__; print(__version__)')
          [ "$TAG" = "v$version" ] || { echo "tag $TAG is not v$version (heading_gui/_version.py)"; exit 1; }
      - name: Bundle and archive
        run: bash installer/build_linux.sh
      - name: Smoke test the archive, unpacked as a user would
        run: |
          mkdir -p "$RUNNER_TEMP/user"
          tar -xzf dist/heading-gui-*-linux-*.tar.gz -C "$RUNNER_TEMP/user"
          uv run python installer/smoke_test.py "$RUNNER_TEMP/user/heading-gui/heading-gui"
      - name: Upload the archive
        if: startsWith(github.ref, 'refs/tags/')
        uses: actions/upload-artifact@v4
        with:
          name: heading-gui-linux-x86_64
          path: dist/heading-gui-*-linux-*.tar.gz
          if-no-files-found: error

  windows:
    runs-on: windows-latest
    timeout-minutes: 60
    steps:
      - uses: actions/checkout@v4
      - uses: actions/setup-python@v5
        with:
          python-version: "3.11"
      - uses: astral-sh/setup-uv@v6
      - run: uv sync --locked
      - name: The tag is the version
        if: startsWith(github.ref, 'refs/tags/')
        shell: bash
        env:
          TAG: ${{ github.ref_name }}
        run: |
          version=$(uv run python -c 'from heading_gui import __version__; print(__version__)')
          [ "$TAG" = "v$version" ] || { echo "tag $TAG is not v$version (heading_gui/_version.py)"; exit 1; }
      - name: PyInstaller bundle
        run: uv run pyinstaller --noconfirm --clean --distpath dist --workpath build\pyinstaller installer\heading-gui.spec
      - name: Smoke test the bundle
        run: uv run python installer\smoke_test.py dist\heading-gui\heading-gui-cli.exe
      - name: Installer (Inno Setup's iscc)
        shell: pwsh
        run: |
          $inno = Join-Path ${env:ProgramFiles(x86)} "Inno Setup 6"
          if (-not (Get-Command iscc -ErrorAction SilentlyContinue) -and -not (Test-Path "$inno\ISCC.exe")) {
            choco install innosetup --no-progress -y
          }
          $env:PATH = "$inno;$env:PATH"
          iscc installer\heading-gui.iss
          if ($LASTEXITCODE -ne 0) { throw "iscc failed ($LASTEXITCODE)" }
      - name: Smoke test the installer (a silent per-user install, then the installed program)
        shell: pwsh
        run: |
          $setup = Get-ChildItem dist\heading-gui-*-setup.exe | Select-Object -First 1
          $dir = Join-Path $env:RUNNER_TEMP "heading-gui-installed"
          $setupArgs = @("/VERYSILENT", "/SUPPRESSMSGBOXES", "/NORESTART", "/CURRENTUSER", "/DIR=`"$dir`"")
          $p = Start-Process -FilePath $setup.FullName -ArgumentList $setupArgs -Wait -PassThru
          if ($p.ExitCode -ne 0) { throw "$($setup.Name) exited with $($p.ExitCode)" }
          uv run python installer\smoke_test.py "$dir\heading-gui-cli.exe"
          if ($LASTEXITCODE -ne 0) { throw "smoke test of the installed program failed" }
      - name: Upload the installer
        if: startsWith(github.ref, 'refs/tags/')
        uses: actions/upload-artifact@v4
        with:
          name: heading-gui-windows-setup
          path: dist/heading-gui-*-setup.exe
          if-no-files-found: error
