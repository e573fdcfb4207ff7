-- catalog_relations: every relation of the catalog a caller may name (`queries.relations.fetch`):
-- its name, its kind ('macro', 'view', 'table', or 'value' for a scalar macro without
-- parameters, `parameter_defaults`: one struct) and, for a table macro, its parameter names.
create or replace view catalog_relations as
with macros as (
    select
        function_name as name,
        'macro' as kind,
        parameters
    from duckdb_functions()
    where function_type = 'table_macro' and database_name = current_database()
),

values_ as (
    select
        function_name as name,
        'value' as kind,
        cast([] as varchar []) as parameters
    from duckdb_functions()
    where
        function_type = 'macro'
        and database_name = current_database()
        and len(parameters) = 0
),

views as (
    select
        view_name as name,
        'view' as kind,
        cast([] as varchar []) as parameters
    from duckdb_views()
    where not internal and database_name = current_database()
),

tables as (
    select
        table_name as name,
        'table' as kind,
        cast([] as varchar []) as parameters
    from duckdb_tables()
    where database_name = current_database()
),

final as (
    select * from macros
    union all
    select * from values_
    union all
    select * from views
    union all
    select * from tables
)

select * from final
