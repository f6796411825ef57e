-- Motion-mode intervals of the recordings that have no labels (no activity, no labelled segment):
-- runs of consecutive accepted windows with one predicted mode, from the `applied` predictions of
-- the model named by [classify] applied_model, merged when a window starts no later than
-- merge_gap_s (s) after the previous one ends. A rejected window (maximum posterior below the
-- reject threshold, 4.3) belongs to no interval and so breaks a run. Times in s, recording clock.
with unlabelled as (
    select recording_id from recording_labels where not has_labels
),
accepted as (
    select p.recording_id, p.window_start_s as start_s, p.window_end_s as end_s,
           p.predicted_label as label, p.posterior, p.model
    from window_predictions p
    join unlabelled u using (recording_id)
    where p.scheme = 'applied'
      and p.model = $model
      and not p.rejected
      and p.predicted_label is not null
),
ordered as (
    select *,
           lag(end_s) over w as prev_end_s,
           lag(label) over w as prev_label
    from accepted
    window w as (partition by recording_id order by start_s)
),
runs as (
    select *,
           sum(case when prev_end_s is null or label <> prev_label or start_s > prev_end_s + $merge_gap_s
                    then 1 else 0 end)
               over (partition by recording_id order by start_s rows between unbounded preceding and current row)
               ::integer as interval_index
    from ordered
),
final as (
    select recording_id, interval_index, label,
           any_value(model) as model,
           min(start_s) as start_s,
           max(end_s) as end_s,
           count(*) as n_windows,
           avg(posterior) as mean_posterior
    from runs
    group by recording_id, interval_index, label
    order by recording_id, interval_index
)
select * from final
