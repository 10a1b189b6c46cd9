//! API keys over HTTP (see [`crate::access::keys`]):
//!
//! - `POST /admin/keys` `{"name": NAME}` with the admin token: makes a key; 201
//!   `{"name", "key"}` — the only time the key is shown.
//! - `GET /admin/keys` with the admin token: `{"keys": [{"name", "origin",
//!   "created_at_ms", "revoked_at_ms", "permissions"}]}`.
//! - `DELETE /admin/keys/<name>` with the admin token: revokes it; requests with it are
//!   refused (401) from then on.
//! - `PUT /admin/keys/<name>/permissions` `{"permissions": ["http_seats"]}` with the admin
//!   token: gives the key exactly these rights (`[]` takes them away); `http_seats` lets
//!   it name HTTP seats ([`crate::http_seat`]). Counts at once, on every replica.
//! - `POST /keys` `{"name": NAME}`, with `--open-registration`: anyone makes a key, at most
//!   `--registrations-per-hour` from one address (429 `"quota": "registrations"` past it);
//!   403 when registration is off.
//!
//! 409 when the name is taken, 400 for a bad name.

use crate::access::keys::{KeyError, Origin};
use crate::access::Client;
use crate::http::admin::authorize;
use crate::http::api::{answer, discard_body, name_body, read_json, ApiError};
use crate::AppState;
use axum::extract::{Path, Request, State};
use axum::http::{HeaderMap, StatusCode};
use axum::response::{IntoResponse, Response};
use axum::{Extension, Json};
use serde_json::json;
use std::sync::Arc;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// Largest body of a key request (`{"name": ...}`).
const MAX_BODY: usize = 4096;

/// The routes of this module.
pub fn routes() -> OpenApiRouter<Arc<AppState>> {
    OpenApiRouter::new()
        .routes(routes!(admin_create, admin_list))
        .routes(routes!(admin_revoke))
        .routes(routes!(admin_permit))
        .routes(routes!(register))
}

impl From<KeyError> for ApiError {
    fn from(e: KeyError) -> ApiError {
        match e {
            KeyError::BadName(_) => ApiError::bad(e.to_string()).at("name"),
            KeyError::Taken(_) => ApiError::new(StatusCode::CONFLICT, e.to_string()).at("name"),
            KeyError::Unknown(_) => ApiError::new(StatusCode::NOT_FOUND, e.to_string()).at("name"),
            KeyError::BadPermission(_) => ApiError::bad(e.to_string()).at("permissions"),
            KeyError::Db(_) => ApiError::internal(e.to_string()),
        }
    }
}

fn admin(s: &AppState, headers: &HeaderMap) -> Result<(), ApiError> {
    authorize(s.config.admin_token(), headers)
}

/// Reads `{"name": NAME}`.
async fn name_of(s: &AppState, request: Request) -> Result<String, ApiError> {
    let body = read_json(request, MAX_BODY, s.config.body_read_timeout()).await?;
    name_body(&body, "the key's name")
}

/// A made key's answer.
fn made(name: String, key: String) -> Response {
    (
        StatusCode::CREATED,
        Json(json!({ "name": name, "key": key })),
    )
        .into_response()
}

#[utoipa::path(
    post,
    path = "/admin/keys",
    tag = "keys",
    operation_id = "admin_create_key",
    request_body = crate::http::openapi::NameRequest,
    security(("admin_token" = [])),
    responses(
        (status = 201, description = "The key, shown this once", body = crate::http::openapi::MadeKey),
        (status = 400, description = "A bad name", body = crate::http::api::ApiError),
        (status = 401, description = "Without the admin token", body = crate::http::api::ApiError),
        (status = 403, description = "The admin routes are off", body = crate::http::api::ApiError),
        (status = 409, description = "The name is taken", body = crate::http::api::ApiError),
    ),
)]
async fn admin_create(State(s): State<Arc<AppState>>, request: Request) -> Response {
    let r = async {
        if let Err(e) = admin(&s, request.headers()) {
            discard_body(request, MAX_BODY);
            return Err(e);
        }
        let name = name_of(&s, request).await?;
        let key = s.keys.create(&name, Origin::Admin).await?;
        tracing::info!(key = %name, "API key made by the operator");
        Ok(made(name, key))
    };
    answer(&s.metrics, "/admin/keys", r.await)
}

#[utoipa::path(
    get,
    path = "/admin/keys",
    tag = "keys",
    operation_id = "admin_list_keys",
    security(("admin_token" = [])),
    responses(
        (status = 200, description = "Every key (never the key itself)", body = crate::http::openapi::KeyList),
        (status = 401, description = "Without the admin token", body = crate::http::api::ApiError),
        (status = 403, description = "The admin routes are off", body = crate::http::api::ApiError),
    ),
)]
async fn admin_list(State(s): State<Arc<AppState>>, headers: HeaderMap) -> Response {
    let r = async {
        admin(&s, &headers)?;
        let keys = s
            .keys
            .list()
            .await
            .map_err(|e| ApiError::internal(format!("{e:#}")))?;
        Ok(Json(json!({ "keys": keys })).into_response())
    };
    answer(&s.metrics, "/admin/keys", r.await)
}

#[utoipa::path(
    delete,
    path = "/admin/keys/{name}",
    tag = "keys",
    operation_id = "admin_revoke_key",
    params(("name" = String, Path, description = "The key's name")),
    security(("admin_token" = [])),
    responses(
        (status = 200, description = "Revoked: requests with it get 401 from now on", body = crate::http::openapi::Revoked),
        (status = 401, description = "Without the admin token", body = crate::http::api::ApiError),
        (status = 403, description = "The admin routes are off", body = crate::http::api::ApiError),
        (status = 404, description = "No such key", body = crate::http::api::ApiError),
    ),
)]
async fn admin_revoke(
    State(s): State<Arc<AppState>>,
    Path(name): Path<String>,
    headers: HeaderMap,
) -> Response {
    let r = async {
        admin(&s, &headers)?;
        s.keys.revoke(&name).await?;
        tracing::info!(key = %name, "API key revoked");
        Ok(Json(json!({ "name": name, "revoked": true })).into_response())
    };
    answer(&s.metrics, "/admin/keys/{name}", r.await)
}

#[utoipa::path(
    post,
    path = "/keys",
    tag = "keys",
    operation_id = "register_key",
    description = "Self-registration (the server started with --open-registration), a few an hour per address.",
    request_body = crate::http::openapi::NameRequest,
    responses(
        (status = 201, description = "The key, shown this once", body = crate::http::openapi::MadeKey),
        (status = 400, description = "A bad name", body = crate::http::api::ApiError),
        (status = 403, description = "Registration is off", body = crate::http::api::ApiError),
        (status = 409, description = "The name is taken", body = crate::http::api::ApiError),
        (status = 429, description = "Over the registrations quota", body = crate::http::api::ApiError),
    ),
)]
async fn register(
    State(s): State<Arc<AppState>>,
    Extension(client): Extension<Client>,
    request: Request,
) -> Response {
    let r = async {
        if !s.config.open_registration {
            discard_body(request, MAX_BODY);
            return Err(ApiError::new(
                StatusCode::FORBIDDEN,
                "self-registration is off: ask the operator for a key (or start the server \
                 with --open-registration)",
            ));
        }
        // The name is checked before the registration counts, so a typo costs nothing.
        let name = name_of(&s, request).await?;
        crate::access::keys::check_name(&name)?;
        s.quotas.check_registration(&client)?;
        let key = s.keys.create(&name, Origin::Registration).await?;
        tracing::info!(key = %name, "API key registered");
        Ok(made(name, key))
    };
    answer(&s.metrics, "/keys", r.await)
}

/// `PUT /admin/keys/<name>/permissions`: what a key may do besides playing.
#[derive(serde::Serialize, utoipa::ToSchema)]
pub struct Permissions {
    /// Each one of `http_seats` (name HTTP seats); an empty list takes them all away.
    pub permissions: Vec<String>,
}

/// Reads `{"permissions": [NAME, ...]}`.
fn permissions_body(body: &[u8]) -> Result<Vec<String>, ApiError> {
    let v: serde_json::Value = serde_json::from_slice(body)
        .map_err(|e| ApiError::bad(format!("the body is not JSON: {e}")))?;
    let serde_json::Value::Object(m) = v else {
        return Err(ApiError::bad("the body must be a JSON object"));
    };
    if let Some(key) = m.keys().find(|k| k.as_str() != "permissions") {
        return Err(ApiError::bad(format!(
            "unknown field '{key}' (the one field is permissions)"
        ))
        .at(key));
    }
    let list = match m.get("permissions") {
        Some(serde_json::Value::Array(a)) => a,
        Some(other) => {
            return Err(
                ApiError::bad(format!("expected a list of names, found {other}")).at("permissions"),
            )
        }
        None => return Err(ApiError::bad("missing: the key's permissions").at("permissions")),
    };
    list.iter()
        .enumerate()
        .map(|(i, p)| match p {
            serde_json::Value::String(s) => Ok(s.clone()),
            other => Err(ApiError::bad(format!("expected a name, found {other}"))
                .at(format!("permissions[{i}]"))),
        })
        .collect()
}

#[utoipa::path(
    put,
    path = "/admin/keys/{name}/permissions",
    tag = "keys",
    operation_id = "admin_permit_key",
    description = "Gives a key exactly these permissions: `http_seats` lets it name HTTP seats (agent servers the server calls).",
    params(("name" = String, Path, description = "The key's name")),
    request_body = Permissions,
    security(("admin_token" = [])),
    responses(
        (status = 200, description = "The key's permissions now", body = Permissions),
        (status = 400, description = "An unknown permission", body = crate::http::api::ApiError),
        (status = 401, description = "Without the admin token", body = crate::http::api::ApiError),
        (status = 403, description = "The admin routes are off", body = crate::http::api::ApiError),
        (status = 404, description = "No such active key", body = crate::http::api::ApiError),
    ),
)]
async fn admin_permit(
    State(s): State<Arc<AppState>>,
    Path(name): Path<String>,
    request: Request,
) -> Response {
    let r = async {
        if let Err(e) = admin(&s, request.headers()) {
            discard_body(request, MAX_BODY);
            return Err(e);
        }
        let body = read_json(request, MAX_BODY, s.config.body_read_timeout()).await?;
        let asked = permissions_body(&body)?;
        let permissions = s.keys.set_permissions(&name, &asked).await?;
        tracing::info!(key = %name, ?permissions, "API key permissions set");
        Ok(Json(json!({ "name": name, "permissions": permissions })).into_response())
    };
    answer(&s.metrics, "/admin/keys/{name}/permissions", r.await)
}
