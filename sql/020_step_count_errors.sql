-- Step-count error of every segment (or whole recording) with a known true step count.
-- rel_error is a signed fraction: (detected - true) / true; its absolute mean is the MAPE.
-- A segment with no detected step stays here with detected_steps = 0 (never dropped), and reason
-- says so.
-- Beside it, the independent cadence check (step_cadence, from the autocorrelation of the norm):
-- cadence_sps (steps/s over the periodic time), cadence_steps (the count it implies),
-- cadence_disagreement ((detected - cadence_steps) / cadence_steps, fraction), cadence_flagged
-- (the counts differ by more than [cadence] max_disagreement, or periodic motion lasts more than
-- [cadence] min_silent_s with no step) and its reason.
with truth as (
    select g.recording_id, g.segment_id, g.start_s, g.end_s, g.true_steps, g.label
    from segments g
    join recordings r on r.recording_id = g.recording_id and r.status = 'ok'
    where g.true_steps is not null and g.true_steps > 0
),
detected as (
    select recording_id, segment_id, count(*) as detected_steps
    from step_segments
    group by recording_id, segment_id
),
-- every detected step of the segment, PDR mode or not: a segment whose steps all lie outside the
-- [classify] pdr_modes (a label `walk` where pdr_modes says walking) says so, not "no step detected"
all_detected as (
    select t.recording_id, t.segment_id, count(*) as n_all
    from truth t
    join steps s on s.recording_id = t.recording_id
     and (s.t_start_s + s.t_end_s) / 2 >= t.start_s and (s.t_start_s + s.t_end_s) / 2 < t.end_s
    group by t.recording_id, t.segment_id
),
cadence as (
    select recording_id, segment_id, cadence_sps, cadence_steps, cadence_disagreement, flagged, reason
    from step_cadence
),
final as (
    select
        t.recording_id,
        t.segment_id,
        t.label,
        t.true_steps,
        coalesce(d.detected_steps, 0) as detected_steps,
        (coalesce(d.detected_steps, 0) - t.true_steps) / t.true_steps::double as rel_error,
        c.cadence_sps,
        c.cadence_steps,
        c.cadence_disagreement,
        c.flagged as cadence_flagged,
        c.reason as cadence_reason,
        case when d.detected_steps is null and a.n_all > 0
             then a.n_all::varchar || ' steps detected in the segment, none in a PDR mode ([classify] pdr_modes; '
                  || coalesce('its label is ' || t.label || ', ', '') || 'see motion_intervals)'
             when d.detected_steps is null then 'no step detected in the segment' end as reason
    from truth t
    left join detected d using (recording_id, segment_id)
    left join all_detected a using (recording_id, segment_id)
    left join cadence c using (recording_id, segment_id)
    order by t.recording_id, t.segment_id
)
select * from final
