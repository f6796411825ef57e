-- Step-count error of every segment (or whole recording) with a known true step count.
-- rel_error is a signed fraction: (detected - true) / true; its absolute mean is the MAPE.
with truth as (
    select g.recording_id, g.segment_id, g.true_steps, g.label
    from segments g
    join recordings r on r.recording_id = g.recording_id and r.status = 'ok'
    where g.true_steps is not null and g.true_steps > 0
),
detected as (
    select recording_id, segment_id, count(*) as detected_steps
    from step_segments
    group by recording_id, segment_id
),
final as (
    select
        t.recording_id,
        t.segment_id,
        t.label,
        t.true_steps,
        coalesce(d.detected_steps, 0) as detected_steps,
        (coalesce(d.detected_steps, 0) - t.true_steps) / t.true_steps::double as rel_error
    from truth t
    left join detected d using (recording_id, segment_id)
    order by t.recording_id, t.segment_id
)
select * from final
