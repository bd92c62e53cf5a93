; Inno Setup 6 script of the Windows installer of heading-gui.
;
;   uv run pyinstaller --noconfirm --clean --distpath dist --workpath build\pyinstaller installer\heading-gui.spec
;   "%ProgramFiles(x86)%\Inno Setup 6\ISCC.exe" installer\heading-gui.iss
;
; Input: dist\heading-gui\ (the PyInstaller folder: heading-gui.exe, the window, and
; heading-gui-cli.exe, the same program for a terminal). Output: dist\heading-gui-VERSION-setup.exe.
; The version is read from heading-gui.exe, whose version resource the spec writes from
; heading_gui/_version.py; ISCC /DAppVersion=X.Y.Z overrides it.
;
; The installer: per-user by default (no administrator needed; "Install for all users" is offered),
; Start-menu entries (heading-gui, heading-gui on the demo trial, Uninstall), an optional desktop
; icon, .hgtrial trial projects opened by heading-gui (optional task, on by default), and an
; uninstaller (Settings -> Apps, or the Start-menu entry) that removes all of it. The user's data
; (%APPDATA%\heading-gui: preferences, autosave, the demo copy) is left in place on uninstall.

#define AppName "heading-gui"
#define MainExe "heading-gui.exe"
#define Root AddBackslash(SourcePath) + ".."
#define DistDir Root + "\dist\heading-gui"
#ifndef AppVersion
  #define AppVersion GetStringFileInfo(DistDir + "\" + MainExe, "ProductVersion")
#endif
#if AppVersion == ""
  #error Cannot read the version from dist\heading-gui\heading-gui.exe: build the PyInstaller folder first
#endif

[Setup]
AppId={{6B1F0C3E-2D4A-4E57-9A8C-5E0D7B3F1A92}
AppName={#AppName}
AppVersion={#AppVersion}
AppVerName={#AppName} {#AppVersion}
AppPublisher=heading-gui
AppComments=Intercomparison of inertial heading sensors after sea trials: verdicts, plots, test protocols
DefaultDirName={autopf}\{#AppName}
DefaultGroupName={#AppName}
DisableProgramGroupPage=yes
PrivilegesRequired=lowest
PrivilegesRequiredOverridesAllowed=dialog
ArchitecturesAllowed=x64compatible
ArchitecturesInstallIn64BitMode=x64compatible
MinVersion=10.0
OutputDir={#Root}\dist
OutputBaseFilename=heading-gui-{#AppVersion}-setup
SetupIconFile={#Root}\resources\icons\heading-gui.ico
UninstallDisplayIcon={app}\{#MainExe}
UninstallDisplayName={#AppName} {#AppVersion}
Compression=lzma2/max
SolidCompression=yes
WizardStyle=modern
ChangesAssociations=yes
CloseApplications=yes

[Tasks]
Name: "association"; Description: "Open .hgtrial trial projects with heading-gui"; GroupDescription: "File types:"
Name: "desktopicon"; Description: "{cm:CreateDesktopIcon}"; GroupDescription: "{cm:AdditionalIcons}"; Flags: unchecked

[Files]
Source: "{#DistDir}\*"; DestDir: "{app}"; Flags: ignoreversion recursesubdirs createallsubdirs

[InstallDelete]
; An update replaces the whole bundle: no stale library of an older version stays behind.
Type: filesandordirs; Name: "{app}\_internal"

[Icons]
Name: "{group}\{#AppName}"; Filename: "{app}\{#MainExe}"; Comment: "Heading sensor intercomparison"
Name: "{group}\{#AppName} (demo trial)"; Filename: "{app}\{#MainExe}"; Parameters: "--demo"; Comment: "Open the built-in demo trial"
Name: "{group}\{cm:UninstallProgram,{#AppName}}"; Filename: "{uninstallexe}"
Name: "{autodesktop}\{#AppName}"; Filename: "{app}\{#MainExe}"; Tasks: desktopicon

[Registry]
; HKA: the current user's classes for a per-user install, the machine's for an all-users install.
Root: HKA; Subkey: "Software\Classes\.hgtrial"; ValueType: string; ValueName: ""; ValueData: "HeadingGui.Trial"; Flags: uninsdeletevalue; Tasks: association
Root: HKA; Subkey: "Software\Classes\.hgtrial\OpenWithProgids"; ValueType: string; ValueName: "HeadingGui.Trial"; ValueData: ""; Flags: uninsdeletevalue; Tasks: association
Root: HKA; Subkey: "Software\Classes\HeadingGui.Trial"; ValueType: string; ValueName: ""; ValueData: "heading-gui trial project"; Flags: uninsdeletekey; Tasks: association
Root: HKA; Subkey: "Software\Classes\HeadingGui.Trial\DefaultIcon"; ValueType: string; ValueName: ""; ValueData: "{app}\{#MainExe},0"; Tasks: association
Root: HKA; Subkey: "Software\Classes\HeadingGui.Trial\shell\open\command"; ValueType: string; ValueName: ""; ValueData: """{app}\{#MainExe}"" ""%1"""; Tasks: association
Root: HKA; Subkey: "Software\Classes\Applications\{#MainExe}\SupportedTypes"; ValueType: string; ValueName: ".hgtrial"; ValueData: ""; Flags: uninsdeletekey

[Run]
Filename: "{app}\{#MainExe}"; Parameters: "--demo"; Description: "Start heading-gui on the demo trial"; Flags: nowait postinstall skipifsilent
