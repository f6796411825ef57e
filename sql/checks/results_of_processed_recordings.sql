-- Per-recording results belong to a recording that was processed (status ok) in this run.
with processed as (
    select recording_id from recordings where status = 'ok'
), results as (
    select 'steps' as table_name, recording_id from steps
    union all select 'allan', recording_id from allan
    union all select 'noise_parameters', recording_id from noise_parameters
    union all select 'window_features', recording_id from window_features
    union all select 'step_event_scores', recording_id from step_event_scores
    union all select 'segment_quality', recording_id from segment_quality
    union all select 'error_model_fits', recording_id from error_model_fits
    union all select 'static_intervals', recording_id from static_intervals
    union all select 'noise_budget', recording_id from noise_budget
)
select distinct table_name, recording_id
from results
where recording_id not in (select recording_id from processed)
