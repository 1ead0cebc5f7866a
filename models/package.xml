<?xml version="1.0"?>
<package format="2">
  <name>kinteach_drake</name>
  <version>0.1.0</version>
  <description>Models for kinteach_drake: the FR3 arm, the wiping tool and the task environments.</description>
  <maintainer email="kinteach@example.org">kinteach_drake developers</maintainer>
  <license>BSD-3-Clause</license>
</package>
