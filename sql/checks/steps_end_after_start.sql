-- A step ends after it starts (steps, pdr_steps).
with bad_steps as (
    select 'steps' as table_name, recording_id, step_index, t_start_s, t_end_s from steps where t_end_s <= t_start_s
), bad_pdr as (
    select 'pdr_steps', recording_id, step_index, t_start_s, t_end_s from pdr_steps where t_end_s <= t_start_s
)
select * from bad_steps
union all
select * from bad_pdr
