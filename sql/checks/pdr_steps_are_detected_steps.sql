-- Every step that feeds PDR is a detected step, and every trajectory point is a PDR step.
with orphan_pdr as (
    select 'pdr_steps' as table_name, p.recording_id, p.step_index
    from pdr_steps p anti join steps s using (recording_id, step_index)
), orphan_track as (
    select 'trajectory', t.recording_id, t.step_index
    from trajectory t anti join pdr_steps p using (recording_id, step_index)
)
select * from orphan_pdr
union all
select * from orphan_track
