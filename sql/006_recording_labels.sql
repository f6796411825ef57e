-- Whether each processed recording has labels: an activity, or at least one labelled segment.
-- A recording without labels is classified window by window (applied scheme), and only its
-- walking steps feed PDR (4.4); see 007_motion_intervals and 008_pdr_steps.
with recs as (
    select recording_id, activity
    from recordings
    where status = 'ok'
),
final as (
    select
        r.recording_id,
        r.activity is not null
            or exists (select 1 from segments g where g.recording_id = r.recording_id and g.label is not null)
            as has_labels
    from recs r
    order by r.recording_id
)
select * from final
