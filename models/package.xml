<?xml version="1.0"?>
<!-- Lets URDF/SDF/YAML files and code say package://flexdrake/... for files under this folder, via
     pydrake's PackageMap.AddPackageXml("models/package.xml") (see flexdrake.models.add_flexdrake_package). -->
<package format="2">
  <name>flexdrake</name>
  <version>0.1.0</version>
  <description>Robot and scene models for flexdrake (UR5e arm, table, flexible-link parameters).</description>
  <maintainer email="flexdrake@example.com">flexdrake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
