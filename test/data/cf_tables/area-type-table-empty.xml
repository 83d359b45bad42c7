<?xml version="1.0"?>
<!-- No area types: the products use no cell_methods "where" clause (cfchecker test). -->
<area_type_table>
  <version_number>0</version_number>
  <date>2026-01-01T00:00:00Z</date>
</area_type_table>
