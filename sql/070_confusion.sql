-- Confusion matrices of every model and evaluation scheme over the window predictions with a true
-- label: n counts the windows classified (not rejected), n_rejected those of the same true and most
-- probable predicted label left unclassified (maximum posterior below reject_threshold). n +
-- n_rejected over a row gives every window of the true label, the windows balanced_accuracy uses.
with preds as (
    select model, scheme, true_label, predicted_label, rejected
    from window_predictions
    where true_label is not null
),
final as (
    select model, scheme, true_label, predicted_label,
           count(*) filter (where not rejected) as n,
           count(*) filter (where rejected) as n_rejected
    from preds
    group by model, scheme, true_label, predicted_label
    order by model, scheme, true_label, predicted_label
)
select * from final
