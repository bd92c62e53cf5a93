<?xml version="1.0" encoding="UTF-8"?>
<!-- The .hgtrial trial project (JSON) as its own file type, opened by heading-gui. -->
<mime-info xmlns="http://www.freedesktop.org/standards/shared-mime-info">
  <mime-type type="application/x-heading-gui-trial">
    <comment>heading-gui trial project</comment>
    <sub-class-of type="application/json"/>
    <icon name="heading-gui"/>
    <glob pattern="*.hgtrial"/>
  </mime-type>
</mime-info>
