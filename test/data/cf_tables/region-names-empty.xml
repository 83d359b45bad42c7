<?xml version="1.0"?>
<!-- No region names: the products use no region variable (cfchecker test). -->
<standardized_region_list>
  <version_number>0</version_number>
  <date>2026-01-01T00:00:00Z</date>
</standardized_region_list>
