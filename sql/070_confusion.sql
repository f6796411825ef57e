-- Confusion matrices of every model and evaluation scheme, counted over the window predictions
-- that were not rejected and have a true label.
with preds as (
    select model, scheme, true_label, predicted_label
    from window_predictions
    where true_label is not null and not rejected
),
final as (
    select model, scheme, true_label, predicted_label, count(*) as n
    from preds
    group by model, scheme, true_label, predicted_label
    order by model, scheme, true_label, predicted_label
)
select * from final
