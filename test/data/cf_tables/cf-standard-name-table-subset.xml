<?xml version="1.0"?>
   <standard_name_table xmlns:xsi="http://www.w3.org/2001/XMLSchema-instance" xsi:noNamespaceSchemaLocation="https://cfconventions.org/Data/schema-files/cf-standard-name-table-2.0.xsd">
   <version_number>93</version_number>
   <conventions>CF-StandardNameTable-93</conventions>
   <first_published>2026-03-17T10:53:20Z</first_published>
   <last_modified>2026-03-17T10:53:20Z</last_modified>
   <institution>Centre for Environmental Data Analysis</institution>
   <contact>support@ceda.ac.uk</contact>

  
   <entry id="depth">
      <canonical_units>m</canonical_units>
      <description>Depth is the vertical distance below the surface.</description>
   </entry>
   <entry id="eastward_sea_water_velocity">
      <canonical_units>m s-1</canonical_units>
      <description>A velocity is a vector quantity. &quot;Eastward&quot; indicates a vector component which is positive when directed eastward (negative westward).</description>
   </entry>
   <entry id="latitude">
      <canonical_units>degree_north</canonical_units>
      <description>Latitude is positive northward; its units of degree_north (or equivalent) indicate this explicitly. In a latitude-longitude system defined with respect to a rotated North Pole, the standard name of grid_latitude should be used instead of latitude. Grid latitude is positive in the grid-northward direction, but its units should be plain degree.</description>
   </entry>
   <entry id="longitude">
      <canonical_units>degree_east</canonical_units>
      <description>Longitude is positive eastward; its units of degree_east (or equivalent) indicate this explicitly. In a latitude-longitude system defined with respect to a rotated North Pole, the standard name of grid_longitude should be used instead of longitude. Grid longitude is positive in the grid-eastward direction, but its units should be plain degree.</description>
   </entry>
   <entry id="northward_sea_water_velocity">
      <canonical_units>m s-1</canonical_units>
      <description>A velocity is a vector quantity. &quot;Northward&quot; indicates a vector component which is positive when directed northward (negative southward).</description>
   </entry>
   <entry id="time">
      <canonical_units>s</canonical_units>
      <description></description>
   </entry>
</standard_name_table>
