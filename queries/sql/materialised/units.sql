-- units: one row of unit conversion factors (`unit_factors`), as a table every metric reads;
-- the factors are bound from queries/units.py, the one place they are written, when the catalog
-- is built.
create or replace table units as
select *
from unit_factors(
    metres_per_mile := $metres_per_mile,
    seconds_per_hour := $seconds_per_hour,
    metres_per_km := $metres_per_km,
    mps_per_mph := $mps_per_mph
)
